"""`pathguard run`: run the daemon against the configured autopilot and LIDAR (what systemd starts)"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys

from pathguard.commands import common
from pathguard.errors import InputError

HELP = "run the daemon against the configured autopilot and LIDAR (what systemd starts)"
LOGS_TO_STDOUT = True  # journald takes the daemon's stdout


def add_arguments(p: argparse.ArgumentParser) -> None:
    common.add_config(p)
    p.add_argument("--connect", metavar="URL", default=None,
                   help="autopilot connection URL, overriding [autopilot] url "
                        "(udpin://0.0.0.0:14550, tcpout://127.0.0.1:5760, serial:///dev/ttyAMA0:921600)")
    p.add_argument("--print-table", action="store_true",
                   help="print the effective 32-row decision table ([avoidance.table] overrides applied) and exit")
    common.add_json(p)


def _table(args: argparse.Namespace) -> int:
    from pathguard.configuration import load_config
    from pathguard.decision.table import DecisionTable

    table = DecisionTable(load_config(args.config).avoidance.table)
    if args.json:
        rows = sorted(table.rows.values(), key=lambda r: (r.case or 99, r.bits))
        common.print_json([{"bits": r.bits, "case": r.case, "decision": r.decision, "nn_side": r.nn_side,
                            "overridden": r.overridden, "aileron_deg": r.surfaces.aileron_deg,
                            "rudder_deg": r.surfaces.rudder_deg, "elevator_deg": r.surfaces.elevator_deg,
                            "throttle_pct": r.surfaces.throttle_pct} for r in rows])
    else:
        common.say(table.render())
    return 0


async def _run(runner, view) -> int:
    """The service run, with a live view when started on a terminal by hand."""
    if view is None:
        return await runner.run()
    from pathguard.console.live_view import status_line

    runner.event_listeners.append(view.poke)
    # Drawn as it is set: a stage over in less than a redraw period (a link up at once) is still seen.
    runner.status_listeners.append(lambda _text: view.poke())
    async with view.shown(lambda: status_line(runner.daemon, runner.events.now() if runner.events else None,
                                              runner.last_status)):
        return await runner.run()


def main(args: argparse.Namespace) -> int:
    if args.print_table:
        return _table(args)
    from pathguard.service.runner import STALL_ENV, Runner, mission_targets
    from pathguard.service.sd_notify import Notifier

    # Taken out of the environment first: the planner worker and MAVSDK must not inherit them.
    notifier = Notifier.from_env(unset=True)
    stall = os.environ.pop(STALL_ENV, "")
    view = common.attach_live_view(args, sys.stdout) if not args.json else None
    try:
        cfg = common.config_from(args)
        targets = mission_targets(cfg)
    except InputError as exc:
        notifier.status(f"configuration error: {exc}")
        raise
    runner = Runner(cfg, config_path=args.config, url=args.connect, notifier=notifier, targets=targets,
                    stall_s=float(stall) if stall else None,
                    log_stream=getattr(args, "_log_stream", None))
    try:
        code = asyncio.run(_run(runner, view))
        if args.json:
            common.print_json(runner.summary())
    finally:
        runner.close()
        notifier.close()
    return code
