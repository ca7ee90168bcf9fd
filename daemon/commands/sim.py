"""`pathguard sim`: the main job on the built-in simulator — a scenario flown end to end."""

from __future__ import annotations

import argparse
import asyncio
import sys
from datetime import datetime
from pathlib import Path

from pathguard.commands import common
from pathguard.configuration import REPO_CONFIG_DIR

HELP = ("fly a scenario end to end against the built-in simulator or an external autopilot such as ArduPlane SITL "
        "(route.png, timeline.png, events.jsonl, flight.tlog, summary.json)")
DEFAULT_SCENARIO = REPO_CONFIG_DIR / "scenarios" / "figure6.toml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", metavar="FILE", default=str(DEFAULT_SCENARIO),
                   help="scenario file or shipped name (default: figure6)")
    common.add_out(p, "the flight record: route.png, timeline.png, events.jsonl, timeline.jsonl, flight.tlog, "
                      "summary.json")
    p.add_argument("--autopilot", metavar="URL", default=None,
                   help="fly against this external autopilot instead of the built-in one, e.g. "
                        "udpin://127.0.0.1:14550 (ArduPlane SITL with --serial0 udpclient:127.0.0.1:14550) or "
                        "tcpout://127.0.0.1:5760; the scenario's TPs and obstacles are placed at its Home")
    p.add_argument("--sitl", nargs="?", const="", default=None, metavar="PATH",
                   help="start ArduPlane SITL (PATH, else $PATHGUARD_SITL_BIN or ../shared/sitl/arduplane) at the "
                        "scenario's Home and takeoff heading, fly against it, and end it afterwards")
    p.add_argument("--autopilot-aircraft", action="store_true",
                   help="with --autopilot: fly the autopilot's own aircraft parameters (e.g. SITL's plane.parm, "
                        "22 m/s) instead of setting the scenario's [vehicle] on it")
    p.add_argument("--speedup", type=float, default=None, metavar="K",
                   help="simulated time runs K times faster than wall time (default 10; with --autopilot, 1: "
                        "give the autopilot's own speedup, e.g. SITL's --speedup)")
    p.add_argument("--seed", type=int, default=0, help="simulator and planner seed (default 0)")
    p.add_argument("--timeout", type=float, default=None, metavar="S", help="give up after S wall seconds")
    common.add_config(p)
    common.add_json(p)


async def _fly(args: argparse.Namespace, out: Path) -> dict:
    if args.sitl is None:
        return await _fly_against(args, out, args.autopilot)
    from pathguard.sim.scenario import load_scenario
    from pathguard.sim.sitl import ArduPlaneSitl

    scenario = load_scenario(args.scenario)
    sitl = ArduPlaneSitl.for_scenario(scenario, binary=args.sitl or None, speedup=args.speedup,
                                      vehicle=not args.autopilot_aircraft)
    async with sitl:
        if not args.json:
            common.say(f"ArduPlane SITL running (pid {sitl.pid}, speedup {args.speedup:g}) on {sitl.url}")
        return await _fly_against(args, out, sitl.url)


async def _fly_against(args: argparse.Namespace, out: Path, autopilot: str | None) -> dict:
    from pathguard.service.sim_flight import SimFlight

    cfg = common.config_from(args)
    async with SimFlight(args.scenario, out_dir=out, speedup=args.speedup, config=cfg, seed=args.seed,
                         autopilot_url=autopilot, scenario_aircraft=not args.autopilot_aircraft) as flight:
        view = getattr(args, "_live_view", None)
        if view is None:
            await flight.finished(args.timeout)
        else:
            from pathguard.console.live_view import status_line

            flight.events.listeners.append(view.poke)
            async with view.shown(lambda: status_line(flight.daemon, flight.now_s(), flight.status_text)):
                await flight.finished(args.timeout)
    return flight.write_report(out)


def main(args: argparse.Namespace) -> int:
    from pathguard.sim.scenario import load_scenario

    load_scenario(args.scenario)  # a bad scenario is exit 2 before anything starts
    if args.autopilot:
        from pathguard.link.transport import parse_url

        parse_url(args.autopilot, "--autopilot")  # a bad URL is exit 2 too
    if args.sitl is not None:
        from pathguard.errors import InputError
        from pathguard.sim.sitl import find_sitl_binary

        if args.autopilot:
            raise InputError("--sitl", "", "give either --sitl or --autopilot, not both")
        if not args.sitl and find_sitl_binary()[0] is None:
            raise InputError("--sitl", "", find_sitl_binary()[1])
    if args.speedup is None:
        args.speedup = 1.0 if args.autopilot or args.sitl is not None else 10.0
    if args.speedup <= 0:
        from pathguard.errors import InputError

        raise InputError("--speedup", "", f"found {args.speedup!r}, expected a value > 0")
    out = Path(args.out) if args.out else Path("out") / datetime.now().strftime("%Y%m%d-%H%M%S")
    if not args.json:
        common.attach_live_view(args, sys.stderr)
    summary = asyncio.run(_fly(args, out))
    if args.json:
        common.print_json(summary)
    else:
        common.say(f"scenario {summary['scenario']}: {'completed' if summary['completed'] else 'NOT completed'}")
        common.say(f"  TPs visited {len(summary['tps_visited'])}/{summary['tps_planned']}: "
                   f"{' '.join(summary['tps_visited'])}")
        common.say(f"  reroutes {summary['reroutes']}, replans {summary['replans']}, collisions "
                   f"{summary['collisions']}, min clearance {summary['min_clearance_m']} m")
        common.say(f"  flight {summary['flight_time_s']} s simulated, {summary['distance_m']} m; "
                   f"wall {summary['wall_time_s']} s")
        if (p := summary.get("predicted")) is not None:
            common.say(f"  first to last TP: predicted {p['first_to_last_tp_m']} m, "
                       f"flown {p['flown_first_to_last_tp_m']} m ({p['difference_pct']:+} %)")
        if "tps_outside_acceptance" in summary:
            closest = summary["tp_closest_m"]
            common.say(f"  TPs flown past outside the acceptance radius: {summary['tps_outside_acceptance']} "
                       f"(closest approach p50 {closest['p50']} m, max {closest['max']} m)")
        common.say(f"  wrote {out}/route.png, timeline.png, events.jsonl, timeline.jsonl, flight.tlog, summary.json")
    return 0 if summary["completed"] else 1
