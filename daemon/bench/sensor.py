"""`pathguard bench sensor`: bytes on a pseudo-terminal -> driver -> Sweep, under CPU load.

An emulator process writes the vendor's frames to a pty at each rate; a second process runs a
CPU-bound planner-like job (2-opt on a random tour) the whole time; this process runs the
driver and the sweep reader on its event loop. Each frame's distance encodes its index, so each
Sweep update is matched to the moment its frame's bytes were written (both processes read
CLOCK_MONOTONIC). Reported per rate: sustained readings/s, p50/p99/max latency from the write
to the Sweep update, and this process's CPU use (all of it is the reader: loop, driver, sweep).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import multiprocessing as mp
import random
import time
from typing import Any

from pathguard.commands import common
from pathguard.configuration import LidarConfig
from pathguard.drivers.base import Reading

HELP = "sensor path latency/rate/CPU over a pty at 500, 1000, 5000 readings/s beside a busy planner"

TARGET = {"rate_hz": 5000, "sustained_readings_per_s": 5000 * 0.97, "p99_ms": 2.0, "cpu_pct": 15.0}
CODE_MOD = 1000  # frame k carries k % CODE_MOD in its distance


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rates", default="500,1000,5000", help="readings/s to test, comma separated")
    p.add_argument("--seconds", type=float, default=3.0, help="measured seconds per rate")
    p.add_argument("--driver", choices=("sf45b", "tfmini"), default="sf45b", help="protocol on the pty")
    p.add_argument("--no-load", action="store_true", help="without the CPU-busy planner process")


def _code_cm(driver: str, k: int) -> int:
    base = 2000 if driver == "sf45b" else 100  # within range for both sensors
    return base + k % CODE_MOD


def _decode(driver: str, range_m: float) -> int:
    base = 2000 if driver == "sf45b" else 100
    return round(range_m * 100) - base


def _feeder(driver: str, rate_hz: float, path_q: Any, stop: Any, write_times: Any) -> None:
    from pathguard.sim.emulators import Pty, SF45BEmulator, TFminiEmulator

    pty = Pty.open()
    try:
        def code(k: int) -> int:
            return _code_cm(driver, k)

        if driver == "sf45b":
            emu: Any = SF45BEmulator(pty.master, rate_hz=rate_hz, distance_cm=code, sweep_deg=55.0,
                                     write_times=write_times)
        else:
            emu = TFminiEmulator(pty.master, rate_hz=rate_hz, distance_cm=code, write_times=write_times)
        path_q.put(pty.path)
        emu.run(stop.is_set)
    finally:
        pty.close()


def _busy_planner(stop: Any) -> None:
    """2-opt passes over a random 150-point tour, forever: the planner's kind of CPU load."""
    rng = random.Random(1)
    pts = [(rng.random(), rng.random()) for _ in range(150)]
    while not stop.is_set():
        tour = list(range(len(pts)))
        rng.shuffle(tour)
        improved = True
        while improved and not stop.is_set():
            improved = False
            for i in range(1, len(tour) - 2):
                a, b = pts[tour[i - 1]], pts[tour[i]]
                for j in range(i + 1, len(tour) - 1):
                    c, d = pts[tour[j]], pts[tour[j + 1]]
                    if math.dist(a, c) + math.dist(b, d) < math.dist(a, b) + math.dist(c, d) - 1e-12:
                        tour[i:j + 1] = reversed(tour[i:j + 1])
                        improved = True
                        b = pts[tour[i]]


def _percentile(sorted_values: list[float], q: float) -> float | None:
    if not sorted_values:
        return None
    idx = min(len(sorted_values) - 1, max(0, math.ceil(q * len(sorted_values)) - 1))
    return sorted_values[idx]


async def _measure(driver_name: str, path: str, rate_hz: float, seconds: float, write_times: Any) -> dict[str, Any]:
    from pathguard.sensing import SweepReader
    from pathguard.service.lidar_factory import make_driver

    cfg = LidarConfig(driver=driver_name, port=path, rate_hz=rate_hz)  # type: ignore[arg-type]
    driver = make_driver(cfg, driver=driver_name, port=path)
    reader = SweepReader(cfg)
    latencies: list[float] = []
    n_frames = len(write_times)
    state = {"k": -1, "readings": 0, "measuring": False}

    async def consume() -> None:
        async for r in driver.readings():
            _on_reading(r)

    def _on_reading(r: Reading) -> None:
        updated = reader.update(r)
        if r.range_m is None:
            return
        code = _decode(driver_name, r.range_m)
        k_prev = state["k"]
        k = code if k_prev < 0 else k_prev + 1 + (code - k_prev - 1) % CODE_MOD
        state["k"] = k
        if not state["measuring"]:
            return
        state["readings"] += 1
        if updated and 0 <= k < n_frames and write_times[k] > 0:
            latencies.append(reader.sweep.t - write_times[k])

    task = asyncio.create_task(consume())
    try:
        deadline = time.monotonic() + 10.0
        while driver.status.readings < max(20, rate_hz * 0.2) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        state["measuring"] = True
        cpu0, t0 = time.process_time(), time.monotonic()
        errors0 = dict(driver.status.errors)
        dropped0 = driver.status.dropped
        await asyncio.sleep(seconds)
        cpu1, t1 = time.process_time(), time.monotonic()
        state["measuring"] = False
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        await driver.close()
    wall = t1 - t0
    lat_ms = sorted(x * 1000.0 for x in latencies)
    errors = {k: v - errors0.get(k, 0) for k, v in driver.status.errors.items() if v - errors0.get(k, 0)}

    def r3(x: float | None) -> float | None:
        return None if x is None else round(x, 3)

    return {
        "rate_hz": rate_hz,
        "sustained_readings_per_s": round(state["readings"] / wall, 1),
        "sweep_updates": len(lat_ms),
        "latency_ms": {"p50": r3(_percentile(lat_ms, 0.50)), "p99": r3(_percentile(lat_ms, 0.99)),
                       "max": r3(lat_ms[-1] if lat_ms else None)},
        "reader_cpu_pct": round(100.0 * (cpu1 - cpu0) / wall, 1),
        "dropped": driver.status.dropped - dropped0,
        "errors": errors,
    }


def run_rate(driver: str, rate_hz: float, seconds: float, load: bool) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    path_q = ctx.Queue()
    n_frames = int(rate_hz * (seconds + 15.0))
    write_times = ctx.Array("d", n_frames, lock=False)
    procs = [ctx.Process(target=_feeder, args=(driver, rate_hz, path_q, stop, write_times), daemon=True)]
    if load:
        procs.append(ctx.Process(target=_busy_planner, args=(stop,), daemon=True))
    for p in procs:
        p.start()
    try:
        path = path_q.get(timeout=20.0)
        return asyncio.run(_measure(driver, path, rate_hz, seconds, write_times))
    finally:
        stop.set()
        for p in procs:
            p.join(5.0)
            if p.is_alive():
                p.terminate()
                p.join(2.0)


def main(args: argparse.Namespace) -> int:
    rates = [float(x) for x in str(args.rates).split(",") if x.strip()]
    results = [run_rate(args.driver, rate, args.seconds, not args.no_load) for rate in rates]
    at_target = next((r for r in results if r["rate_hz"] == TARGET["rate_hz"]), None)
    met = None
    if at_target is not None:
        p99 = at_target["latency_ms"]["p99"]
        met = (at_target["sustained_readings_per_s"] >= TARGET["sustained_readings_per_s"]
               and p99 is not None and p99 <= TARGET["p99_ms"]
               and at_target["reader_cpu_pct"] <= TARGET["cpu_pct"])
    out = {"bench": "sensor", "driver": args.driver, "transport": "pty",
           "load": None if args.no_load else "busy planner process (2-opt, pure Python)",
           "seconds_per_rate": args.seconds, "results": results, "targets": TARGET, "targets_met": met}
    if args.json:
        common.print_json(out)
    else:
        for r in results:
            common.say(f"{r['rate_hz']:>6.0f}/s: sustained {r['sustained_readings_per_s']}/s, latency p50 "
                       f"{r['latency_ms']['p50']} ms p99 {r['latency_ms']['p99']} ms, cpu {r['reader_cpu_pct']} %")
        common.say(f"targets met: {met}")
    return 0
