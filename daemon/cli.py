"""``pathguard``: the command line. Exit codes: 0 ok, 2 usage/config/input error, 1 runtime failure."""

from __future__ import annotations

import argparse
import importlib
import sys

from pathguard import __version__
from pathguard.commands import COMMANDS
from pathguard.errors import InputError, NotAvailableError
from pathguard.logs import LEVELS, STDERR, STDOUT, configure_logging, flush_logs, get_logger

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pathguard",
        description="Collision avoidance and route optimization for ArduPilot fixed-wing UAVs.",
    )
    parser.add_argument("--version", action="version", version=f"pathguard {__version__}")
    parser.add_argument("--log-level", choices=LEVELS, default=None,
                        help="log level (default: [log] level of the config)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"pathguard.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    module = args._module
    # Commands that print results keep stdout for them; daemons log to stdout (journald).
    stream = STDOUT if getattr(module, "LOGS_TO_STDOUT", False) else STDERR
    args._log_stream = stream
    configure_logging(args.log_level or "info", stream=stream, queued=True)
    log = get_logger("cli")
    try:
        return int(module.main(args) or 0)
    except InputError as exc:
        sys.stderr.write(f"pathguard {args.command}: error: {exc}\n")
        return EXIT_USAGE
    except NotAvailableError as exc:
        sys.stderr.write(f"pathguard {args.command}: {exc}\n")
        return EXIT_FAILURE
    except KeyboardInterrupt:
        return 130
    except Exception as exc:
        log.exception("command_failed", command=args.command, error=str(exc))
        sys.stderr.write(f"pathguard {args.command}: failed: {exc}\n")
        return EXIT_FAILURE
    finally:
        flush_logs()
