"""`pathguard bench e2e`: avoidance latencies and event-loop lag over repeated obstacle flights.

Each run flies a shipped obstacle scenario end to end (simulator, real MAVSDK, daemon, worker
process). The daemon times, in wall seconds from the reading that caused the decision:
the reflex command issued, the NN reroute verified on the autopilot, and the SGA mission
active. A loop-lag monitor runs beside the daemon; the lag while the worker replans is
reported on its own.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import statistics
import subprocess
import sys
import time
from typing import Any

from pathguard.commands import common
from pathguard.report.stats import percentiles_ms

HELP = "end-to-end avoidance latency (reading -> command, NN accepted, SGA active) and event-loop lag"
SCENARIOS = ("figure6", "left_turn", "right_turn", "climb", "two_obstacles")
TARGETS_MS = {"reading_to_command": 5.0, "reading_to_nn_accepted": 100.0, "reading_to_sga_active": 1000.0,
              "loop_lag": 2.0}
# On real ArduPlane a mission item costs one 50 Hz loop each way: the reroute's upload and read-back dominate.
SITL_TARGETS_MS = {"reading_to_command": 5.0, "reading_to_nn_accepted": 300.0, "reading_to_sga_active": 1500.0,
                   "loop_lag": 2.0}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repeats", type=int, default=3, help="flights per scenario (default 3)")
    p.add_argument("--speedup", type=float, default=None, help="simulator speedup (default 10; with --sitl 1)")
    p.add_argument("--sitl", nargs="?", const="", default=None, metavar="PATH",
                   help="fly against real ArduPlane SITL (PATH, else $PATHGUARD_SITL_BIN or ../shared/sitl/arduplane) "
                        "started for each flight at the scenario's Home, heading and aircraft")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), metavar="NAME")
    p.add_argument("--quick", action="store_true", help="one flight of left_turn (a smoke run)")
    p.add_argument("--in-process", action="store_true",
                   help="run the simulated autopilot as a thread of this process (default: its own process, "
                        "as an autopilot is, so its work does not count as the daemon's loop lag)")


@contextlib.contextmanager
def _vehicle_process(name: str, speedup: float, seed: int, in_process: bool, sitl: str | None = None):
    """The simulated autopilot: ``pathguard sim-vehicle`` in its own process (or None: in-process), or
    ArduPlane SITL when ``sitl`` is given ("" for the default binary)."""
    if sitl is not None:
        from pathguard.sim.scenario import load_scenario
        from pathguard.sim.sitl import ArduPlaneSitl

        with ArduPlaneSitl.for_scenario(load_scenario(name), binary=sitl or None, speedup=speedup) as proc:
            yield proc.url
        return
    if in_process:
        yield None
        return
    from pathguard.service.sim_flight import free_udp_port
    from pathguard.sim.scenario import load_scenario

    port = free_udp_port()
    scenario = load_scenario(name)
    proc = subprocess.Popen([sys.executable, "-m", "pathguard", "sim-vehicle", "--mavlink", f"udpout:127.0.0.1:{port}",
                             "--speedup", str(speedup), "--seed", str(seed), "--scenario", scenario.source],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        yield f"udpin://127.0.0.1:{port}"
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


async def _one(name: str, speedup: float, seed: int, in_process: bool = False,
               sitl: str | None = None) -> dict[str, Any]:
    from pathguard.service.sim_flight import SimFlight

    t0 = time.monotonic()
    with _vehicle_process(name, speedup, seed, in_process, sitl) as url:
        flight = SimFlight(name, speedup=speedup, seed=seed, autopilot_url=url)
        async with flight:
            completed = await flight.finished()
            summary = flight.summary()
            lat = flight.daemon.decision.latency if flight.daemon.decision else None
            events = flight.events.events
    monitor = flight.loop_lag  # sampled from the flight's start to its end
    # Replan windows in monotonic time: from each request to its answer.
    starts = [t0 + e["t_s"] for e in events if e["kind"] == "replan_requested"]
    ends = [t0 + e["t_s"] for e in events
            if e["kind"] in ("replan", "replan_discarded", "replan_cancelled", "worker_failed")]
    windows = [(a, min([b for b in ends if b >= a], default=a + 1.0)) for a in starts]
    return {"scenario": name, "completed": completed and summary["completed"], "collisions": summary["collisions"],
            "reroutes": summary["reroutes"], "replans": summary["replans"],
            "min_clearance_m": summary["min_clearance_m"], "wall_s": round(time.monotonic() - t0, 1),
            "_reflex": lat.reflex if lat else [], "_nn": lat.nn if lat else [], "_sga": lat.sga if lat else [],
            "_lag": [lag for _, lag in monitor.samples], "_lag_replan": monitor.lags_between(windows)}


def main(args: argparse.Namespace) -> int:
    common.config_from(args)
    names = ["left_turn"] if args.quick else args.scenarios
    repeats = 1 if args.quick else args.repeats
    if args.speedup is None:
        args.speedup = 1.0 if args.sitl is not None else 10.0
    targets = SITL_TARGETS_MS if args.sitl is not None else TARGETS_MS
    runs = []
    for name in names:
        for seed in range(repeats):
            runs.append(asyncio.run(_one(name, args.speedup, seed, args.in_process, args.sitl)))
    pooled = {key: [x for r in runs for x in r[f"_{key}"]] for key in ("reflex", "nn", "sga", "lag", "lag_replan")}
    latency = {"reading_to_command": percentiles_ms(pooled["reflex"]),
               "reading_to_nn_accepted": percentiles_ms(pooled["nn"]),
               "reading_to_sga_active": percentiles_ms(pooled["sga"])}
    lag = {"all": percentiles_ms(pooled["lag"]), "while_replanning": percentiles_ms(pooled["lag_replan"])}
    met = {key: latency[key]["p99"] is not None and latency[key]["p99"] <= limit
           for key, limit in targets.items() if key in latency}
    lag_p99 = lag["while_replanning"]["p99"]
    met["loop_lag"] = lag_p99 is not None and lag_p99 <= targets["loop_lag"]
    result = {
        "benchmark": "e2e", "speedup": args.speedup, "repeats": repeats,
        "autopilot": "ArduPlane SITL" if args.sitl is not None else (
            "thread of this process" if args.in_process else "pathguard sim-vehicle process"),
        "runs": [{k: v for k, v in r.items() if not k.startswith("_")} for r in runs],
        "completed": sum(r["completed"] for r in runs), "flights": len(runs),
        "median_wall_s": statistics.median(r["wall_s"] for r in runs),
        "latency_ms": latency, "loop_lag_ms": lag, "targets_ms": targets, "targets_met": met,
    }
    if args.json:
        common.print_json(result)
    else:
        for key, value in latency.items():
            common.say(f"{key:24s} p50 {value['p50']} ms  p99 {value['p99']} ms  (n={value['n']})")
        common.say(f"{'loop lag while replanning':24s} p99 {lag['while_replanning']['p99']} ms  "
                   f"max {lag['while_replanning']['max']} ms")
        common.say(f"flights completed {result['completed']}/{result['flights']}; targets met {met}")
    return 0
