"""`pathguard upload`: plan a mission, upload it to the autopilot and verify it"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import time
from pathlib import Path

from pathguard.commands import common
from pathguard.configuration import Config

HELP = "plan a mission, upload it to the autopilot and verify it"

EXIT_OK, EXIT_NOT_VERIFIED = 0, 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", metavar="MISSION", help="mission file (.plan or .waypoints) with Home and the TPs")
    p.add_argument("--connect", metavar="URL", default=None,
                   help="autopilot URL, e.g. udpin://0.0.0.0:14550, tcpout://127.0.0.1:5760, "
                        "serial:///dev/ttyAMA0:921600 (default: autopilot.url of the config)")
    p.add_argument("--algorithm", choices=("sga", "nn", "random", "file"), default=None,
                   help="tour algorithm (default: planner.algorithm of the config); 'file' keeps the file's order")
    p.add_argument("--seed", type=int, default=None, help="random seed for the planner")
    common.add_config(p)
    common.add_json(p)


def main(args: argparse.Namespace) -> int:
    cfg = common.config_from(args)
    return asyncio.run(_run(args, cfg))


def _plan(args: argparse.Namespace, cfg: Config):
    from pathguard.missions.files import load_mission
    from pathguard.planning import plan_tour

    mission = load_mission(Path(args.mission))
    algorithm = args.algorithm or cfg.planner.algorithm
    t0 = time.perf_counter()
    if algorithm == "file":
        tp_order = list(range(len(mission.tps)))
    else:
        seed = args.seed if args.seed is not None else cfg.planner.seed
        order = plan_tour(mission.points_xy(), start=0, closed=True, algorithm=algorithm, seed=seed)
        tp_order = [i - 1 for i in order if i != 0]  # index 0 is Home
    plan_ms = (time.perf_counter() - t0) * 1000
    return mission, algorithm, tp_order, plan_ms


async def _run(args: argparse.Namespace, cfg: Config) -> int:
    from pathguard.link import Vehicle, build_mission_items, item_summary
    from pathguard.link.missions import with_home_passes

    mission, algorithm, tp_order, plan_ms = _plan(args, cfg)
    home = (mission.home.lat_deg, mission.home.lon_deg)
    route = with_home_passes([(mission.tps[i].lat_deg, mission.tps[i].lon_deg) for i in tp_order], home,
                             cfg.mission, takeoff=cfg.mission.takeoff)
    items = build_mission_items(route, cfg.mission, home=home)
    autopilot = dataclasses.replace(cfg.autopilot, url=args.connect) if args.connect else cfg.autopilot
    t0 = time.perf_counter()
    async with Vehicle(autopilot, cfg.mission) as vehicle:
        connect_ms = (time.perf_counter() - t0) * 1000
        result = await vehicle.upload_mission(items)
        identity = dataclasses.asdict(vehicle.identity) if vehicle.identity else None
    out = {
        "mission": str(args.mission),
        "url": autopilot.url,
        "autopilot": identity,
        "algorithm": algorithm,
        "order": [mission.tps[i].label for i in tp_order],
        "items": [item_summary(it) for it in items],
        "verified": result.verified,
        "outcome": result.outcome,
        "attempts": result.attempts,
        "plan_ms": round(plan_ms, 2),
        "connect_ms": round(connect_ms, 2),
        "upload_ms": round(result.upload_ms, 2),
        "verify_ms": round(result.verify_ms, 2),
        "rejected_seq": result.rejected_seq,
        "rejected_reason": result.rejected_reason,
        "mismatches": [str(m) for m in result.mismatches],
        "error": result.error,
    }
    if args.json:
        common.print_json(out)
    else:
        _report(out)
    return EXIT_OK if result.verified else EXIT_NOT_VERIFIED


def _report(out: dict) -> None:
    ap = out["autopilot"] or {}
    common.say(f"autopilot: {ap.get('autopilot')} {ap.get('vehicle')} firmware {ap.get('firmware')} at {out['url']}")
    common.say(f"tour ({out['algorithm']}): {' -> '.join(out['order'])}")
    for it in out["items"]:
        common.say(f"  {it['seq']:4d} {it['command']:<22} {it['lat_deg']:12.7f} {it['lon_deg']:12.7f} "
                   f"{it['alt_m']:8.2f} m  p2={it['param2']:g}")
    state = "verified" if out["verified"] else f"NOT verified ({out['outcome']}: {out['error']})"
    common.say(f"{len(out['items'])} items {state}: plan {out['plan_ms']:.1f} ms, connect {out['connect_ms']:.1f} ms, "
               f"upload {out['upload_ms']:.1f} ms, verify {out['verify_ms']:.1f} ms, attempts {out['attempts']}")
    for m in out["mismatches"][:10]:
        common.say(f"  mismatch: {m}")
