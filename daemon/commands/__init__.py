"""One module per subcommand, each with ``HELP``, ``add_arguments(parser)`` and ``main(args)``."""

from __future__ import annotations

# CLI name -> module in this package, in the order ``pathguard --help`` lists them.
COMMANDS: dict[str, str] = {
    "run": "run",
    "sim": "sim",
    "sim-vehicle": "sim_vehicle",
    "review": "review",
    "plan": "plan",
    "upload": "upload",
    "lidar": "lidar",
    "bench": "bench",
    "check-config": "check_config",
    "install-service": "install_service",
}
