"""The planner's front end: plan a tour or a route over points in the local frame (ENU metres)."""

from __future__ import annotations

import itertools
import multiprocessing.synchronize
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pathguard.logs import get_logger
from pathguard.planning.construct import nn_order, random_order
from pathguard.planning.flown_order import FlownSearch, refine_flown, wider_acceptance
from pathguard.planning.obstacles import DetourGraph, Obstacle, as_obstacles
from pathguard.planning.problem import check_index, distance_matrix, make_problem, validate_points
from pathguard.planning.sga import PRESETS, SgaParams, deadline_stop, run_sga

Algorithm = Literal["sga", "nn", "random", "given"]
ALGORITHMS: tuple[str, ...] = ("sga", "nn", "random", "given")
Cancel = Callable[[], bool] | threading.Event | multiprocessing.synchronize.Event
ObstacleLike = Obstacle | tuple[float, float, float]


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class PlannedRoute:
    """A planned route: the visiting order and the waypoints to fly, detour points included."""

    order: list[int]  # permutation of range(n): start first (and ``end`` last for an open path)
    waypoints_xy: np.ndarray  # (k, 2) ENU metres; a closed route repeats its start as the last row
    point_index: np.ndarray  # (k,) index of the point at each waypoint row, -1 for a detour point
    length_m: float  # flown length along waypoints_xy
    ms: float  # wall time of the call
    algorithm: str
    seed_length_m: float | None = None  # SGA only: its nearest-neighbour seed after local search
    initial_length_m: float | None = None  # SGA only: the best tour of its initial population
    generations: int = 0
    # ``flown`` given: the SGA's tour before the flown search, and the moves that search kept
    polyline_order: list[int] | None = None
    flown_moves: int = 0
    accept_m: float | None = None  # ``flown`` given: the acceptance radius its TP waypoints are flown with


def _stop_callable(cancel: Cancel | None) -> Callable[[], bool] | None:
    if cancel is None:
        return None
    if hasattr(cancel, "is_set"):
        return cancel.is_set  # threading.Event and multiprocessing.Event alike
    if callable(cancel):
        return cancel
    raise ValueError(f"cancel must be a callable or an Event, found {cancel!r}")


def _params(params: SgaParams | str | None) -> SgaParams:
    if params is None:
        return PRESETS["default"]
    if isinstance(params, SgaParams):
        return params
    if params in PRESETS:
        return PRESETS[params]
    raise ValueError(f"unknown SGA preset {params!r}, expected one of {sorted(PRESETS)} or an SgaParams")


def _prepare(points: object, start: int, end: int | None, closed: bool, obstacles: Iterable[ObstacleLike]):
    xy = validate_points(points)
    n = len(xy)
    start = check_index("start", start, n)
    if end is not None:
        end = check_index("end", end, n)
    graph = None
    obs = as_obstacles(obstacles)
    if obs:
        graph = DetourGraph(obs)
        cost = graph.cost_matrix(xy)
    else:
        cost = distance_matrix(xy)
    problem = make_problem(cost, start, end, closed)
    return xy, cost, problem, graph


def plan_route(points: object, *, start: int = 0, end: int | None = None, closed: bool = True,
               algorithm: Algorithm = "sga", params: SgaParams | str | None = None,
               deadline_s: float | None = None, seed: int | None = None,
               obstacles: Iterable[ObstacleLike] = (), cancel: Cancel | None = None,
               flown: FlownSearch | None = None) -> PlannedRoute:
    """Plan a route over ``points`` ((n, 2) ENU metres) and return it with detour waypoints.

    ``closed=True``: a tour from ``start`` over every point and back (Eq. 1 of the paper).
    ``closed=False``: an open path from ``start``; with ``end`` given, it finishes at ``end``
    (the in-flight replan: current position -> remaining TPs -> Home).
    ``algorithm="given"``: the points in the order given, ``start`` first (and ``end`` last), round
    the obstacles: a route already chosen, for its detours and a flight check.
    ``params``: an SgaParams or a preset name ("default", "paper") for ``algorithm="sga"``.
    ``deadline_s`` bounds the wall time (the best route so far is returned, always valid);
    ``cancel`` (callable, threading.Event or multiprocessing.Event) is polled at least every
    generation and returns the best route so far. The same ``seed`` gives the same route when
    the deadline does not cut the search short.
    ``flown`` (SGA, no obstacles, a closed tour or a path with its end): the SGA's tour is then
    improved for ``flown.budget_s`` more for the flight ``flown.model`` makes of it
    (``planning.flown_order``), its TP waypoints at the acceptance radius ``accept_m`` chosen up to
    ``flown.accept_max_m`` (``flown_order.wider_acceptance``); ``length_m`` stays the polyline's.
    """
    t0 = time.perf_counter()
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}, expected one of {list(ALGORITHMS)}")
    if deadline_s is not None and not deadline_s > 0.0:
        raise ValueError(f"deadline_s must be positive, found {deadline_s!r}")
    sga_params = _params(params)
    stop_cancel = _stop_callable(cancel)
    should_stop = deadline_stop(None if deadline_s is None else deadline_s - (time.perf_counter() - t0), stop_cancel)
    xy, cost, problem, graph = _prepare(points, start, end, closed, obstacles)
    seed_length = initial_length = None
    generations = 0
    if algorithm == "nn":  # no generator: numpy.random's first use costs ~8 ms, and NN runs on the event loop
        order = nn_order(cost, problem.start, problem.end)
    elif algorithm == "given":
        order = _given_order(len(xy), problem.start, problem.end)
    elif algorithm == "random":
        order = random_order(len(xy), problem.start, problem.end, np.random.default_rng(seed))
    else:
        result = run_sga(problem, sga_params, np.random.default_rng(seed), should_stop,
                         restart_on_stall=deadline_s is not None)
        order = problem.path(result.tour)
        seed_length = _open_cost(problem, result.seed_cost)
        initial_length = _open_cost(problem, result.initial_cost)
        generations = result.generations
    polyline_order, moves, accept = None, 0, None
    if flown is not None and algorithm == "sga" and graph is None and flown.budget_s > 0 \
            and (closed or end is not None):
        polyline_order = order
        order, moves, accept = _fly_search(xy, order, closed, flown, stop_cancel)
    waypoints, index = _waypoints(xy, order, closed, graph)
    length = _length(cost, order, closed)
    ms = (time.perf_counter() - t0) * 1e3
    # looked up per call: a logger bound at import would keep the logging set-up of import time
    get_logger("planning").debug("route_planned", algorithm=algorithm, n=len(xy), closed=closed,
                                 length_m=round(length, 2), ms=round(ms, 3),
                                 obstacles=0 if graph is None else len(graph.obstacles))
    return PlannedRoute(order, waypoints, index, length, ms, algorithm, seed_length, initial_length, generations,
                        polyline_order, moves, accept)


def _given_order(n: int, start: int, end: int | None) -> list[int]:
    if start != 0 or end not in (None, n - 1):
        raise ValueError(f"a given order starts at point 0 and ends at point {n - 1}: found start {start}, end {end}")
    return list(range(n))


def _fly_search(xy: np.ndarray, order: list[int], closed: bool, flown: FlownSearch,
                cancel: Callable[[], bool] | None) -> tuple[list[int], int, float]:
    stop = deadline_stop(flown.budget_s, cancel)
    path = [*order, order[0]] if closed else list(order)
    accept = flown.accept_m
    if flown.accept_max_m > flown.accept_m and not flown.passed_cost_m:  # a price on passing keeps the radius
        accept = wider_acceptance(xy, path, flown.model, flown.accept_m, flown.accept_max_m, should_stop=stop)
    got = refine_flown(xy, path, flown.model, accept, passed_cost_m=flown.passed_cost_m, should_stop=stop)
    return (got.path[:-1] if closed else got.path), got.moves, accept


def _open_cost(problem, tour_cost: float) -> float:
    """Path length of an open problem's tour cost (the dummy's penalty edge taken off)."""
    if problem.closed or problem.end is not None:
        return tour_cost
    return tour_cost - float(problem.cost[problem.n, :problem.n].max())


def _length(cost: np.ndarray, order: Sequence[int], closed: bool) -> float:
    o = np.asarray(order)
    total = float(cost[o[:-1], o[1:]].sum())
    return total + float(cost[o[-1], o[0]]) if closed else total


def _waypoints(xy: np.ndarray, order: list[int], closed: bool,
               graph: DetourGraph | None) -> tuple[np.ndarray, np.ndarray]:
    legs = list(itertools.pairwise(order)) + ([(order[-1], order[0])] if closed else [])
    rows: list[np.ndarray] = [xy[order[:1]]]
    index: list[np.ndarray] = [np.array(order[:1])]
    for a, b in legs:
        if graph is not None:
            extra = graph.detour(a, b)
            if len(extra):
                rows.append(extra)
                index.append(np.full(len(extra), -1))
        rows.append(xy[[b]])
        index.append(np.array([b]))
    return np.concatenate(rows), np.concatenate(index).astype(int)


def plan_tour(points: object, *, start: int = 0, closed: bool = True, algorithm: Algorithm = "sga",
              deadline_s: float | None = None, seed: int | None = None, obstacles: Iterable[ObstacleLike] = (),
              end: int | None = None, params: SgaParams | str | None = None,
              cancel: Cancel | None = None) -> list[int]:
    """The visiting order of ``plan_route`` (a permutation of range(n) beginning with ``start``)."""
    return plan_route(points, start=start, end=end, closed=closed, algorithm=algorithm, params=params,
                      deadline_s=deadline_s, seed=seed, obstacles=obstacles, cancel=cancel).order


def nearest_neighbour(points: object, start: int = 0, end: int | None = None,
                      obstacles: Iterable[ObstacleLike] = ()) -> list[int]:
    """Nearest-neighbour order from ``start`` (``end``, if given, last): the tactical reroute."""
    xy = validate_points(points)
    start = check_index("start", start, len(xy))
    if end is not None:
        end = check_index("end", end, len(xy))
        if end == start:
            raise ValueError(f"an open path cannot end where it starts (start = end = {start})")
    obs = as_obstacles(obstacles)
    cost = DetourGraph(obs).cost_matrix(xy) if obs else distance_matrix(xy)
    return nn_order(cost, start, end)


def tour_length(points: object, order: Sequence[int], closed: bool = True,
                obstacles: Iterable[ObstacleLike] = ()) -> float:
    """Length in metres of visiting ``points`` in ``order`` (back to the first if ``closed``)."""
    xy = validate_points(points)
    o = [int(i) for i in order]
    if sorted(o) != list(range(len(xy))):
        raise ValueError(f"order must be a permutation of range({len(xy)}), found {order!r}")
    obs = as_obstacles(obstacles)
    if obs:
        return _length(DetourGraph(obs).cost_matrix(xy), o, closed)
    seg = xy[o[1:]] - xy[o[:-1]]
    total = float(np.sqrt((seg**2).sum(axis=1)).sum())
    return total + float(np.hypot(*(xy[o[0]] - xy[o[-1]]))) if closed else total
