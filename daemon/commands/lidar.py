"""`pathguard lidar`: read a LIDAR and print rates, errors and per-sector ranges"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import time
from typing import Any

from pathguard.commands import common
from pathguard.drivers.benewake import MODELS
from pathguard.sensing import SweepReader
from pathguard.service.lidar_factory import DRIVERS, make_driver

HELP = "read a LIDAR and print rates, errors and per-sector ranges"


def add_arguments(p: argparse.ArgumentParser) -> None:
    common.add_config(p)
    common.add_json(p)
    p.add_argument("--driver", choices=DRIVERS, default=None, help="sensor driver (default: [lidar] driver)")
    p.add_argument("--port", metavar="DEV", default=None, help="serial device (default: [lidar] port)")
    p.add_argument("--baud", metavar="B", type=int, default=None, help="baud rate (default: [lidar] baud)")
    p.add_argument("--seconds", metavar="S", type=float, default=5.0, help="how long to read (default 5)")
    p.add_argument("--model", choices=MODELS, default="tfmini-s", help="Benewake model for --driver tfmini")


async def measure(reader: SweepReader, driver: Any, seconds: float) -> dict[str, Any]:
    t0 = time.monotonic()
    task = asyncio.create_task(reader.run(driver))
    try:
        await asyncio.sleep(seconds)
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        await driver.close()
    elapsed = time.monotonic() - t0
    st = driver.status
    sweep = reader.sweep
    errors = dict(st.errors)
    for kind, n in reader.errors.items():
        errors[kind] = errors.get(kind, 0) + n
    return {
        "driver": type(driver).__name__,
        "seconds": round(elapsed, 3),
        "readings": st.readings,
        "readings_per_s": round(st.readings / elapsed, 1) if elapsed > 0 else 0.0,
        "valid_ratio": round(st.valid_ratio, 4),
        "errors": errors,
        "dropped": st.dropped,
        "connected": st.connected,
        "connects": st.connects,
        "unbinned": reader.unbinned,
        "sectors": {n: s.range_m for n, s in sweep.sectors.items()},
        "blocked": sweep.blocked,
        "unhealthy_sectors": list(sweep.health.unhealthy_sectors),
    }


def main(args: argparse.Namespace) -> int:
    cfg = common.config_from(args)
    driver = make_driver(cfg.lidar, driver=args.driver, port=args.port, baud=args.baud, model=args.model)
    reader = SweepReader(cfg.lidar)
    result = asyncio.run(measure(reader, driver, args.seconds))
    if args.json:
        common.print_json(result)
        return 0
    common.say(f"{result['driver']}: {result['readings']} readings in {result['seconds']} s "
               f"= {result['readings_per_s']} readings/s, valid {100 * result['valid_ratio']:.1f} %"
               f", dropped {result['dropped']}, connects {result['connects']}")
    errs = ", ".join(f"{k} {v}" for k, v in sorted(result["errors"].items())) or "none"
    common.say(f"errors: {errs}")
    for name, rng in result["sectors"].items():
        shown = "no return" if rng is None else f"{rng:.2f} m"
        flag = " BLOCKED" if result["blocked"][name] else ""
        stale = " (no valid reading)" if name in result["unhealthy_sectors"] else ""
        common.say(f"  {name:<5} {shown}{flag}{stale}")
    return 0
