"""`pathguard plan`: plan a mission file's tour and write the route picture and mission files.

The tour runs over Home (point 0) and the TPs (points 1..n, in file order) and back to Home.
``--json`` prints ``algorithms``: name -> ``length_m`` (the tour's polyline, the paper's Eq. 1; also as
``euclidean_length_m``), ``predicted_flown_m`` and ``predicted_time_s`` (the tour flown by the
``[aircraft]`` through ArduPlane's guidance, Home to Home: ``pathguard.planning.flown``), ``ms``,
``order`` (points, Home first), ``tp_order`` (0-based TP indices in visiting order) and
``predicted_passed`` (TPs the flight takes only by crossing the line square to the leg, never inside
their waypoint's acceptance radius: ArduPlane's "Passed waypoint", not "Reached"),
``predicted_outside_acceptance`` (TPs the predicted track never comes within ``[mission]
acceptance_radius_m`` of) and ``accept_m`` (the acceptance radius of the TP waypoints: the mission's, or the
wider one the flight search chose up to ``[planner] accept_max_m``); the SGA's tour is improved for
its flight for ``[planner] flown_search_s`` (``flown_moves``; ``polyline_tour``: the SGA's tour before,
as flown); and ``aircraft``, what the prediction flew. The mission files written follow the SGA's order (with
``all``) or the one algorithm's, each TP with its ``accept_m``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import threading
import time

import numpy as np

from pathguard.commands import common
from pathguard.errors import InputError, found_expected
from pathguard.missions.files import load_mission, write_plan, write_waypoints
from pathguard.planning import FlownSearch, PlannedRoute, plan_route, sga_params_from_config, tour_length
from pathguard.planning.flown import FlownPrediction, FlyingModel, predict_flown

HELP = "plan a mission file's tour and write the route picture and mission files"
ORDER_ALL = ("random", "nn", "sga")  # the paper's Figure 5, left to right
PROGRESS_EVERY_S = 1.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", metavar="MISSION", help="mission file (.plan or .waypoints)")
    p.add_argument("--algorithm", choices=(*ORDER_ALL, "all"), default=None,
                   help="tour algorithm, or all three side by side (default: [planner] algorithm)")
    p.add_argument("--deadline-ms", type=float, default=None, metavar="N",
                   help="wall-time bound of each algorithm in milliseconds (default: none)")
    p.add_argument("--seed", type=int, default=None, metavar="S", help="random seed (default: [planner] seed)")
    common.add_out(p, "route.png, mission.plan and mission.waypoints")
    common.add_config(p)
    common.add_json(p)


def _plan_with_progress(name: str, run) -> PlannedRoute:
    """Run one planner in a thread, printing a progress line on stderr each second it takes."""
    box: dict[str, object] = {}

    def target() -> None:
        try:
            box["route"] = run()
        except BaseException as exc:  # handed to the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=target, name=f"plan-{name}", daemon=True)
    t0 = time.perf_counter()
    worker.start()
    while worker.join(PROGRESS_EVERY_S) or worker.is_alive():
        sys.stderr.write(f"planning {name}: {time.perf_counter() - t0:.0f} s\n")
        sys.stderr.flush()
    if "error" in box:
        raise box["error"]  # type: ignore[misc]
    return box["route"]  # type: ignore[return-value]


def _flight(p: FlownPrediction, tps_xy: np.ndarray, visit_m: float) -> dict[str, float | int]:
    return {"predicted_flown_m": round(p.length_m, 1), "predicted_time_s": round(p.time_s, 1),
            "predicted_passed": p.passed, "predicted_outside_acceptance": p.outside(tps_xy, visit_m)}


def main(args: argparse.Namespace) -> int:
    cfg = common.config_from(args)
    if args.deadline_ms is not None and not args.deadline_ms > 0:
        raise InputError("--deadline-ms", "", found_expected(args.deadline_ms, "a positive number of milliseconds"))
    mission = load_mission(args.mission)  # MissionFileError -> exit 2
    algorithm = args.algorithm or cfg.planner.algorithm
    names = ORDER_ALL if algorithm == "all" else (algorithm,)
    params = sga_params_from_config(cfg.planner)
    seed = args.seed if args.seed is not None else cfg.planner.seed
    deadline_s = None if args.deadline_ms is None else args.deadline_ms / 1e3
    points = mission.points_xy()  # Home at 0, then the TPs

    flying = FlyingModel.of(cfg.aircraft, alt_amsl_m=mission.home.alt_m + cfg.mission.cruise_alt_m)
    accept = cfg.mission.acceptance_radius_m
    flown = FlownSearch(flying, accept, cfg.planner.flown_search_s, cfg.planner.passed_cost_m,
                        cfg.planner.accept_max_m) if cfg.planner.flown_search_s > 0 else None
    routes: dict[str, PlannedRoute] = {}
    for name in names:
        routes[name] = _plan_with_progress(name, lambda name=name: plan_route(
            points, start=0, closed=True, algorithm=name, params=params, deadline_s=deadline_s, seed=seed,
            flown=flown))
    radius = {name: r.accept_m if r.accept_m is not None else accept for name, r in routes.items()}
    fine = {"track_every_s": 0.2}  # the track sampled finely enough to tell how close it comes to each TP
    predicted = {name: predict_flown(r.waypoints_xy, radius[name], flying, **fine) for name, r in routes.items()}
    before = {name: predict_flown(points[[*r.polyline_order, 0]], accept, flying, **fine)
              for name, r in routes.items() if r.polyline_order is not None}

    out = common.out_dir(args)
    chosen = routes["sga" if "sga" in routes else names[0]]
    tp_order = [i - 1 for i in chosen.order[1:]]
    optimized = mission.reordered(tp_order)
    write_plan(out / "mission.plan", optimized, accept_m=radius[chosen.algorithm])
    write_waypoints(out / "mission.waypoints", optimized, accept_m=radius[chosen.algorithm])
    from pathguard.planning.figure import draw_routes

    draw_routes(out / "route.png", points, [routes[n] for n in names], predicted=[predicted[n] for n in names])
    files = [str(out / f) for f in ("route.png", "mission.plan", "mission.waypoints")]

    if args.json:
        common.print_json({
            "mission": str(args.mission),
            "tps": len(mission.tps),
            "aircraft": {**dataclasses.asdict(flying), "turn_radius_m": round(flying.turn_radius_m(), 1),
                         "acceptance_radius_m": accept},
            "algorithms": {name: {"length_m": round(r.length_m, 3), "euclidean_length_m": round(r.length_m, 3),
                                  **_flight(predicted[name], points[1:], accept), "accept_m": radius[name],
                                  "ms": round(r.ms, 3), "order": r.order,
                                  "tp_order": [i - 1 for i in r.order[1:]],
                                  **({"flown_moves": r.flown_moves, "polyline_tour": {
                                      "euclidean_length_m": round(tour_length(points, r.polyline_order), 3),
                                      **_flight(before[name], points[1:], accept), "order": r.polyline_order}}
                                     if name in before else {})}
                           for name, r in routes.items()},
            "written": chosen.algorithm,
            "files": files,
        })
    else:
        common.say(f"{args.mission}: Home + {len(mission.tps)} TPs; flown at {flying.airspeed_m_s:g} m/s, "
                   f"{flying.bank_limit_deg:g} deg bank, NAVL1_PERIOD {flying.navl1_period_s:g} s "
                   f"(turns of {flying.turn_radius_m():.0f} m)")
        for name, r in routes.items():
            p = predicted[name]
            common.say(f"  {name:<7} length {r.length_m:10.1f} m   predicted flight {p.length_m:8.0f} m "
                       f"in {p.time_s:6.0f} s, TPs at {radius[name]:g} m, {p.passed} passed outside it   "
                       f"time {r.ms:9.2f} ms")
            if name in before:
                common.say(f"          (its polyline tour, before {r.flown_moves} moves for the flight: "
                           f"{before[name].length_m:.0f} m, {before[name].passed} passed)")
        common.say(f"wrote {', '.join(files)} ({chosen.algorithm} order)")
    return 0
