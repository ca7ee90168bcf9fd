"""`pathguard bench NAME`: run one benchmark (a module in pathguard.bench) and print JSON."""

from __future__ import annotations

import argparse
import importlib

from pathguard.commands import common

HELP = "run a benchmark and print JSON: plan, sensor, link, e2e, faults, fidelity, avoid"

# benchmark name -> module in pathguard.bench
BENCHES = ("plan", "sensor", "link", "e2e", "faults", "fidelity", "avoid")


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name in BENCHES:
        try:
            module = importlib.import_module(f"pathguard.bench.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"pathguard.bench.{name}":
                raise
            continue  # not built yet
        b = sub.add_parser(name, help=module.HELP, description=module.HELP)
        common.add_config(b)
        common.add_json(b)
        module.add_arguments(b)
        b.set_defaults(_bench=module)


def main(args: argparse.Namespace) -> int:
    return int(args._bench.main(args) or 0)
