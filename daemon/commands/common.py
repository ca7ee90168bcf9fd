"""Flags and helpers shared by the subcommands, so each flag means the same everywhere."""

from __future__ import annotations

import argparse
import json
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

from pathguard.configuration import Config, load_config
from pathguard.logs import configure_logging


def add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="PATH", default=None,
                   help="configuration file (default: config/pathguard.toml of the project)")


def add_out(p: argparse.ArgumentParser, what: str = "results") -> None:
    p.add_argument("--out", metavar="DIR", default=None,
                   help=f"folder for {what} (default: out/<timestamp>/)")


def add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def config_from(args: argparse.Namespace) -> Config:
    """Load the config named by ``--config`` and apply its [log] settings unless overridden."""
    cfg = load_config(getattr(args, "config", None))
    configure_logging(getattr(args, "log_level", None) or cfg.log.level, cfg.log.format,
                      stream=getattr(args, "_log_stream", None))
    return cfg


def out_dir(args: argparse.Namespace) -> Path:
    out = Path(args.out) if getattr(args, "out", None) else Path("out") / datetime.now().strftime(
        "%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    return out


def attach_live_view(args: argparse.Namespace, stream: Any) -> Any:
    """On a terminal, a live view on ``stream``: the command's logs go above its status line
    (``args._live_view``; the command sets its ``status``). Off a terminal nothing changes."""
    from pathguard.console.live_view import LiveView

    if not LiveView.wanted(stream):
        return None
    view = LiveView(stream, lambda: "starting...")
    args._live_view = view
    args._log_stream = view.log_sink
    configure_logging(getattr(args, "log_level", None) or "info", stream=view.log_sink)
    return view


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, sort_keys=False, default=str)
    sys.stdout.write("\n")
    sys.stdout.flush()


def say(text: str = "") -> None:
    """Human-readable command output (the CLI's report, not a log event)."""
    sys.stdout.write(text + "\n")
    sys.stdout.flush()
