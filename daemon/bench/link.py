"""`pathguard bench link`: mission upload+verify and command round trips against the built-in simulator."""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import statistics
import time

from pathguard.commands import common
from pathguard.service.sim_flight import free_udp_port

HELP = "autopilot link: upload+verify time for 20 and 200 items, reposition round trip p50/p99"

SIZES = (20, 200)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repeats", type=int, default=5, help="uploads per mission size (default 5)")
    p.add_argument("--commands", type=int, default=200, help="reposition commands timed (default 200)")


def main(args: argparse.Namespace) -> int:
    cfg = common.config_from(args)
    out = asyncio.run(_run(cfg, max(1, args.repeats), max(2, args.commands)))
    if args.json:
        common.print_json(out)
    else:
        for size, r in out["upload_verify"].items():
            common.say(f"{size:>4} items: upload {r['upload_ms_p50']:.1f} ms, verify {r['verify_ms_p50']:.1f} ms, "
                       f"total p50 {r['total_ms_p50']:.1f} ms (max {r['total_ms_max']:.1f}), all verified: "
                       f"{r['all_verified']}")
        c = out["reposition_ack_ms"]
        common.say(f"reposition accepted: p50 {c['p50']:.2f} ms, p99 {c['p99']:.2f} ms over {c['n']}")
    return 0


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


async def _run(cfg, repeats: int, commands: int) -> dict:
    from pathguard.link import Vehicle, build_mission_items
    from pathguard.sim.autopilot import SimAutopilot

    port = free_udp_port()
    sim = SimAutopilot(f"udpout:127.0.0.1:{port}", warmup_s=0.5)
    sim.start()
    autopilot = dataclasses.replace(cfg.autopilot, url=f"udpin://127.0.0.1:{port}")
    out: dict = {"bench": "link", "autopilot": "built-in SimAutopilot over loopback UDP (MAVSDK raw:// bridge)",
                 "upload_verify": {}, "reposition_ack_ms": {}}
    try:
        async with Vehicle(autopilot, cfg.mission) as vehicle:
            await vehicle.wait_ready(30.0)
            frame = vehicle.frame
            for size in SIZES:
                waypoints = size - 3 if cfg.mission.takeoff else size - 2
                route = [(40.0 * (i % 25), 40.0 * (i // 25) + 100.0) for i in range(waypoints)]
                items = build_mission_items(route, cfg.mission, frame)
                up, ver, tot, ok = [], [], [], True
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    result = await vehicle.upload_mission(items)
                    tot.append((time.perf_counter() - t0) * 1000)
                    up.append(result.upload_ms)
                    ver.append(result.verify_ms)
                    ok = ok and result.verified
                out["upload_verify"][str(len(items))] = {
                    "items": len(items), "repeats": repeats, "all_verified": ok,
                    "upload_ms_p50": round(statistics.median(up), 2), "verify_ms_p50": round(statistics.median(ver), 2),
                    "total_ms_p50": round(statistics.median(tot), 2), "total_ms_max": round(max(tot), 2)}
            rtts = []
            for i in range(commands):
                lat, lon, _ = frame.to_geodetic([300.0 * (1 if i % 2 else -1), 300.0])
                rtts.append(await vehicle.reposition(lat, lon, 60.0, loiter_radius_m=80.0) * 1000)
            out["reposition_ack_ms"] = {"n": len(rtts), "p50": round(_pct(rtts, 0.5), 3),
                                        "p99": round(_pct(rtts, 0.99), 3), "max": round(max(rtts), 3)}
    finally:
        await asyncio.get_running_loop().run_in_executor(None, sim.stop)
    return out
