"""`pathguard bench plan`: tour quality and time of random, NN, SGA (paper, default) and references.

Reproducible instances (seeded): uniform points in a 1000 x 1000 m square, clustered points and
jittered survey grids. Per instance every method runs on one core of this machine; lengths are
compared with the best found on that instance (``gap_pct``), and with Held-Karp's exact optimum
where n <= 12. OR-Tools (guided local search, same time budget) and LKH (elkai) run when the
optional ``[bench]`` extra is installed.

The fixed-wing section flies each tour through ArduPlane's guidance (``planning.flown``: L1, bank
limit, acceptance radius and finish line) at several airspeeds and reports the predicted flown
length against the Euclidean one: what the tour costs an aircraft that cannot turn on the spot;
then the same tour improved for that flight as the daemon does before takeoff (``planning.flown_order``,
``FLOWN_BUDGET_S`` each; its TPs at the acceptance radius ``wider_acceptance`` picks up to ACCEPT_MAX_M,
``flown_search_accept_m``) and flown again, with the TPs each flight passes outside its waypoints'
acceptance radius (``passed``) and those its track leaves outside ACCEPT_M (``outside``). Beside them the Dubins
TSP anchor (``planning.dubins``: the same tour improved for paths of the turn radius, headings chosen
from eight per point): its Dubins length, and the flight ArduPlane's guidance makes of that order.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import statistics
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from pathguard.commands import common
from pathguard.planning import nearest_neighbour, plan_route
from pathguard.planning.dubins import improve_order
from pathguard.planning.flown import FlyingModel, predict_flown
from pathguard.planning.flown_order import refine_flown, wider_acceptance
from pathguard.planning.problem import distance_matrix
from pathguard.planning.sga import deadline_stop

HELP = "route optimizer: length and time of random, NN, SGA (paper, default), OR-Tools GLS and LKH"
SIDE_M = 1000.0
NN_REPEATS = 50  # NN is timed as the median of this many calls (it runs in well under a millisecond)
ACCEPT_M = 15.0  # the acceptance radius the fixed-wing section flies (WP_RADIUS of the shipped scenarios)
ACCEPT_MAX_M = 30.0  # the widest the flown search may give the TPs ([planner] accept_max_m's default)
FIXED_WING = (("uniform", 100, 3), ("grid", 100, 2))  # layout, n, seeds
FIXED_WING_QUICK = (("uniform", 25, 1),)
FLOWN_BUDGET_S, FLOWN_BUDGET_QUICK_S = 10.0, 1.0  # the flown search's wall time per tour
AIRSPEEDS_M_S = (10.0, 16.0, 22.0)  # at 45 deg bank and NAVL1_PERIOD 15 s: turns of ~16, ~28 and ~50 m


# --- reference solvers: exact Held-Karp, OR-Tools GLS and LKH (elkai); the last two are the
# optional [bench] extra and are skipped when they cannot be imported.

SCALE = 1000.0  # OR-Tools and LKH take integer costs: millimetres


def version_of(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def closed_length(cost: np.ndarray, tour: list[int]) -> float:
    t = np.asarray(tour)
    return float(cost[t, np.roll(t, -1)].sum())


def held_karp(cost: np.ndarray) -> float:
    """Exact shortest closed tour length (vectorized over subsets; n <= 15)."""
    n = cost.shape[0]
    if n <= 3:
        return closed_length(cost, list(range(n)))
    m = n - 1  # node 0 is the start; subsets over nodes 1..n-1
    full = 1 << m
    dp = np.full((full, m), np.inf)
    for j in range(m):
        dp[1 << j, j] = cost[0, j + 1]
    c = cost[1:, 1:]
    for size in range(2, m + 1):
        for s in (s for s in range(full) if bin(s).count("1") == size):
            members = [j for j in range(m) if s >> j & 1]
            for j in members:
                prev = s & ~(1 << j)
                ks = [k for k in members if k != j]
                dp[s, j] = np.min(dp[prev, ks] + c[ks, j])
    return float(np.min(dp[full - 1] + cost[1:, 0]))


def ortools_gls(cost: np.ndarray, start: int, time_s: float) -> tuple[list[int], float] | None:
    """OR-Tools routing with guided local search for ``time_s``; (tour, ms), None if not installed."""
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError:
        return None
    t0 = time.perf_counter()
    n = cost.shape[0]
    manager = pywrapcp.RoutingIndexManager(n, 1, start)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(np.rint(cost * SCALE).astype(np.int64).tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    search.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    # the budget counts from the call, like the SGA's deadline: model set-up is part of it
    remaining_ms = max(1, int((time_s - (time.perf_counter() - t0)) * 1e3))
    search.time_limit.FromMilliseconds(remaining_ms)
    solution = routing.SolveWithParameters(search)
    if solution is None:
        return None
    index, tour = routing.Start(0), []
    while not routing.IsEnd(index):
        tour.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return tour, (time.perf_counter() - t0) * 1e3


def lkh(cost: np.ndarray, runs: int) -> tuple[list[int], float] | None:
    """LKH via elkai with ``runs`` trials; (tour, ms), None if not installed."""
    try:
        import elkai
    except ImportError:
        return None
    t0 = time.perf_counter()
    tour = elkai.DistanceMatrix(np.rint(cost * SCALE).astype(np.int64).tolist()).solve_tsp(runs=runs)
    if len(tour) > 1 and tour[0] == tour[-1]:
        tour = tour[:-1]
    return [int(v) for v in tour], (time.perf_counter() - t0) * 1e3


@dataclass(frozen=True)
class Case:
    layout: str
    n: int
    seeds: int
    budgets_s: tuple[float, ...]  # SGA default and OR-Tools at these wall-time budgets


FULL = (
    Case("uniform", 12, 10, ()),
    Case("uniform", 25, 5, ()),
    Case("uniform", 50, 5, (0.25,)),
    Case("uniform", 100, 7, (0.25, 1.0)),
    Case("uniform", 200, 5, (1.0,)),
    Case("uniform", 1000, 2, (5.0,)),
    Case("clustered", 100, 5, (0.25,)),
    Case("grid", 100, 3, (0.25,)),
)
QUICK = (
    Case("uniform", 12, 2, ()),
    Case("uniform", 50, 1, (0.1,)),
    Case("clustered", 25, 1, ()),
)


def instance(layout: str, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng([n, seed, len(layout)])
    if layout == "uniform":
        return rng.uniform(0.0, SIDE_M, (n, 2))
    if layout == "clustered":
        centres = rng.uniform(0.15 * SIDE_M, 0.85 * SIDE_M, (max(2, n // 20), 2))
        pick = rng.integers(len(centres), size=n)
        return np.clip(centres[pick] + rng.normal(0.0, 0.04 * SIDE_M, (n, 2)), 0.0, SIDE_M)
    if layout == "grid":  # a survey: rows of photo points, a few metres of GPS jitter
        side = int(np.ceil(np.sqrt(n)))
        gx, gy = np.meshgrid(np.arange(side), np.arange(side))
        xy = np.stack([gx.ravel(), gy.ravel()], axis=1)[:n] * (SIDE_M / side)
        return xy + rng.normal(0.0, 2.0, xy.shape)
    raise ValueError(f"unknown layout {layout!r}")


def _run_case(case: Case, seed: int, references: bool) -> tuple[list[dict], dict]:
    xy = instance(case.layout, case.n, seed)
    cost = distance_matrix(xy)
    rows: list[dict] = []

    def add(method: str, length: float, ms: float, **extra: object) -> None:
        rows.append({"method": method, "length_m": length, "ms": ms, **extra})

    for algorithm in ("random", "nn"):
        r = plan_route(xy, algorithm=algorithm, seed=seed)
        add(algorithm, r.length_m, r.ms)
    for preset in ("paper", "default"):
        r = plan_route(xy, algorithm="sga", params=preset, seed=seed)
        add(f"sga_{preset}", r.length_m, r.ms, seed_length_m=r.seed_length_m,
            initial_length_m=r.initial_length_m, generations=r.generations)
    for budget in case.budgets_s:
        r = plan_route(xy, algorithm="sga", params="default", seed=seed, deadline_s=budget)
        add(f"sga_default@{budget:g}s", r.length_m, r.ms, seed_length_m=r.seed_length_m)
        if references:
            got = ortools_gls(cost, 0, budget)
            if got is not None:
                add(f"ortools_gls@{budget:g}s", closed_length(cost, got[0]), got[1])
    if references:
        got = lkh(cost, runs=1 if case.n > 200 else 10)
        if got is not None:
            add("lkh", closed_length(cost, got[0]), got[1])
    optimum = held_karp(cost) if case.n <= 12 else None
    best = min(r["length_m"] for r in rows)
    if optimum is not None:
        best = min(best, optimum)
    lkh_len = next((r["length_m"] for r in rows if r["method"] == "lkh"), None)
    for r in rows:
        r["gap_pct"] = 100.0 * (r["length_m"] / best - 1.0)
        if lkh_len is not None:
            r["gap_lkh_pct"] = 100.0 * (r["length_m"] / lkh_len - 1.0)
        if optimum is not None:
            r["optimal"] = r["length_m"] <= optimum * (1.0 + 1e-9)
    nn_times = []
    for _ in range(NN_REPEATS):
        t0 = time.perf_counter()
        nearest_neighbour(xy, 0)
        nn_times.append((time.perf_counter() - t0) * 1e3)
    info = {"nn_call_ms": statistics.median(nn_times)}
    return rows, info


def fixed_wing(cases: tuple[tuple[str, int, int], ...], airspeeds: tuple[float, ...],
               budget_s: float = FLOWN_BUDGET_S) -> list[dict]:
    """The SGA tour (Euclidean objective) of each instance flown at each airspeed, then improved for that
    flight for ``budget_s`` and flown again: medians over seeds of the Euclidean and the predicted flown
    lengths, the TPs passed outside the acceptance radius, the planning, search and prediction times."""
    fine = {"track_every_s": 0.2}
    out = []
    for layout, n, seeds in cases:
        # The tour does not depend on the aircraft: planned once per instance, flown at every airspeed.
        points = [instance(layout, n, seed) for seed in range(seeds)]
        routes = [plan_route(xy, algorithm="sga", params="default", seed=seed) for seed, xy in enumerate(points)]
        for v in airspeeds:
            model = FlyingModel(airspeed_m_s=v, bank_limit_deg=45.0, navl1_period_s=15.0)
            rows = []
            for xy, route in zip(points, routes, strict=True):
                t0 = time.perf_counter()
                flown = predict_flown(route.waypoints_xy, ACCEPT_M, model)
                predict_ms = (time.perf_counter() - t0) * 1e3
                flown = predict_flown(route.waypoints_xy, ACCEPT_M, model, **fine)
                t0 = time.perf_counter()
                path = [*route.order, route.order[0]]
                accept = wider_acceptance(xy, path, model, ACCEPT_M, ACCEPT_MAX_M)
                better = refine_flown(xy, path, model, accept, should_stop=deadline_stop(budget_s, None))
                search_ms = (time.perf_counter() - t0) * 1e3
                after = predict_flown(xy[better.path], accept, model, **fine)
                dubins, dubins_m = improve_order(xy, [*route.order, route.order[0]], model.turn_radius_m(),
                                                 budget_s=budget_s)
                dubins_flown = predict_flown(xy[dubins], ACCEPT_M, model).length_m
                rows.append((route.length_m, flown.length_m, flown.passed, flown.outside(xy[1:], ACCEPT_M),
                             after.length_m, after.passed, after.outside(xy[1:], ACCEPT_M), accept, route.ms,
                             search_ms, predict_ms, dubins_m, dubins_flown))
            (euclid, length, passed, outside_before, searched, passed_after, outside_after, accept, plan_ms,
             search_ms, predict_ms, dubins_m, dubins_flown) = (statistics.median(c) for c in zip(*rows, strict=True))
            out.append({"layout": layout, "n": n, "airspeed_m_s": v, "turn_radius_m": round(model.turn_radius_m(), 1),
                        "tour": "sga_default", "euclidean_m": round(euclid, 1), "flown_m": round(length, 1),
                        "flown_over_euclidean": round(length / euclid, 3), "passed": passed,
                        "outside": outside_before, "flown_search_m": round(searched, 1),
                        "flown_search_gain_pct": round(100.0 * (1.0 - searched / length), 2),
                        "flown_search_passed": passed_after, "flown_search_outside": outside_after,
                        "flown_search_accept_m": accept, "dubins_m": round(dubins_m, 1),
                        "dubins_order_flown_m": round(dubins_flown, 1), "plan_ms": round(plan_ms, 1),
                        "flown_search_ms": round(search_ms, 1), "predict_ms": round(predict_ms, 1), "seeds": seeds})
    return out


def _summary(results: dict[tuple[str, int], list[list[dict]]]) -> list[dict]:
    out = []
    for (layout, n), per_seed in results.items():
        by_method: dict[str, list[dict]] = defaultdict(list)
        for rows in per_seed:
            for r in rows:
                by_method[r["method"]].append(r)
        for method, rs in by_method.items():
            row = {
                "layout": layout, "n": n, "method": method, "instances": len(rs),
                "median_length_m": round(statistics.median(r["length_m"] for r in rs), 1),
                "median_ms": round(statistics.median(r["ms"] for r in rs), 3),
                "median_gap_pct": round(statistics.median(r["gap_pct"] for r in rs), 3),
                "max_gap_pct": round(max(r["gap_pct"] for r in rs), 3),
            }
            if all("gap_lkh_pct" in r for r in rs):
                row["median_gap_lkh_pct"] = round(statistics.median(r["gap_lkh_pct"] for r in rs), 3)
            if all("optimal" in r for r in rs):
                row["optimal_fraction"] = sum(r["optimal"] for r in rs) / len(rs)
            out.append(row)
    return out


def _ga_vs_seed(results: dict[tuple[str, int], list[list[dict]]], min_n: int = 50) -> dict:
    """How often, and by how much, SGA default beats its own local-searched NN seed (n >= min_n)."""
    gains, gains_initial = [], []
    for (_, n), per_seed in results.items():
        if n < min_n:
            continue
        for rows in per_seed:
            for r in rows:
                if r["method"] == "sga_default" and r.get("seed_length_m"):
                    gains.append(100.0 * (1.0 - r["length_m"] / r["seed_length_m"]))
                    gains_initial.append(100.0 * (1.0 - r["length_m"] / r["initial_length_m"]))
    if not gains:
        return {"instances": 0}
    return {"instances": len(gains), "min_n": min_n,
            "beats_seed_fraction": round(sum(g > 1e-9 for g in gains) / len(gains), 3),
            "mean_gain_pct": round(statistics.fmean(gains), 3),
            "median_gain_pct": round(statistics.median(gains), 3),
            # against the best of the whole initial population (NN seed and random tours, all local-searched)
            "beats_initial_population_fraction": round(sum(g > 1e-9 for g in gains_initial) / len(gains), 3),
            "mean_gain_vs_initial_population_pct": round(statistics.fmean(gains_initial), 3)}


def _targets(summary: list[dict], ga_vs_seed: dict, nn_ms: dict[int, float]) -> dict:
    def row(layout: str, n: int, method: str) -> dict | None:
        return next((r for r in summary if (r["layout"], r["n"], r["method"]) == (layout, n, method)), None)

    t: dict[str, object] = {}
    r12 = row("uniform", 12, "sga_default")
    if r12:
        t["n12_optimal_fraction"] = r12.get("optimal_fraction")
        t["n12_median_ms"] = r12["median_ms"]
    for budget in (0.25, 1.0):
        r = row("uniform", 100, f"sga_default@{budget:g}s")
        if r:
            t[f"n100_gap_lkh_pct@{budget:g}s"] = r.get("median_gap_lkh_pct")
            o = row("uniform", 100, f"ortools_gls@{budget:g}s")
            if o:
                t[f"n100_ortools_gap_lkh_pct@{budget:g}s"] = o.get("median_gap_lkh_pct")
                t[f"n100_sga_not_longer_than_ortools@{budget:g}s"] = r["median_length_m"] <= o["median_length_m"]
    if 100 in nn_ms:
        t["n100_nn_ms"] = round(nn_ms[100], 4)
    r = row("uniform", 1000, "sga_default@5s")
    if r:
        t["n1000_gap_lkh_pct@5s"] = r.get("median_gap_lkh_pct")
        t["n1000_median_ms"] = r["median_ms"]
    t["ga_beats_seed_fraction"] = ga_vs_seed.get("beats_seed_fraction")
    return t


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="a few small instances only (a smoke run of seconds)")
    p.add_argument("--no-references", action="store_true", help="skip OR-Tools and LKH even when installed")


def main(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    cases = QUICK if args.quick else FULL
    references = not args.no_references
    results: dict[tuple[str, int], list[list[dict]]] = defaultdict(list)
    nn_ms: dict[int, list[float]] = defaultdict(list)
    for case in cases:
        for seed in range(case.seeds):
            rows, info = _run_case(case, seed, references)
            results[(case.layout, case.n)].append(rows)
            if case.layout == "uniform":
                nn_ms[case.n].append(info["nn_call_ms"])
    summary = _summary(results)
    ga = _ga_vs_seed(results)
    nn_median = {n: statistics.median(v) for n, v in nn_ms.items()}
    report = {
        "bench": "plan",
        "quick": bool(args.quick),
        "solvers": {name: version_of(name) if references else None for name in ("ortools", "elkai")},
        "summary": summary,
        "nn_call_ms": {str(n): round(v, 4) for n, v in sorted(nn_median.items())},
        "ga_vs_seed": ga,
        "targets": _targets(summary, ga, nn_median),
        "fixed_wing": fixed_wing(FIXED_WING_QUICK if args.quick else FIXED_WING,
                                 AIRSPEEDS_M_S[-1:] if args.quick else AIRSPEEDS_M_S,
                                 FLOWN_BUDGET_QUICK_S if args.quick else FLOWN_BUDGET_S),
        "elapsed_s": round(time.perf_counter() - t0, 1),
    }
    if args.json:
        common.print_json(report)
        return 0
    common.say(f"{'layout':<10}{'n':>5}  {'method':<22}{'length m':>11}{'ms':>10}{'gap %':>8}{'vs LKH %':>9}")
    for r in summary:
        lkh_gap = r.get("median_gap_lkh_pct")
        common.say(f"{r['layout']:<10}{r['n']:>5}  {r['method']:<22}{r['median_length_m']:>11.1f}"
                   f"{r['median_ms']:>10.2f}{r['median_gap_pct']:>8.2f}"
                   f"{'' if lkh_gap is None else f'{lkh_gap:.2f}':>9}")
    common.say(f"NN call ms: {report['nn_call_ms']}")
    common.say(f"GA vs its seed: {ga}")
    common.say(f"targets: {report['targets']}")
    common.say("fixed wing (the SGA tour flown at 45 deg bank, WP radius 15 m):")
    for r in report["fixed_wing"]:
        common.say(f"  {r['layout']:<8}{r['n']:>5}  {r['airspeed_m_s']:>4.0f} m/s "
                   f"(turns of {r['turn_radius_m']:>4.0f} m)  Euclidean {r['euclidean_m']:>8.0f} m"
                   f"  flown {r['flown_m']:>8.0f} m"
                   f"  x{r['flown_over_euclidean']:.2f}  ({r['passed']:g} passed)"
                   f"  improved for the flight {r['flown_search_m']:>8.0f} m ({r['flown_search_gain_pct']:+.1f} %,"
                   f" {r['flown_search_passed']:g} passed)")
    return 0
