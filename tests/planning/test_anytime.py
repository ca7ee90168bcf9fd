"""The planner honours deadlines and cancels, and repeats itself for a seed."""

from __future__ import annotations

import multiprocessing
import threading
import time
from dataclasses import replace

import numpy as np

from pathguard.configuration import PlannerConfig
from pathguard.planning import DEFAULT, PAPER, nearest_neighbour, plan_route, sga_params_from_config

ENDLESS = replace(DEFAULT, generations=None, stall_generations=None)  # stops only when told


def uniform(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 1000.0, (n, 2))


def test_deadline_is_honoured():
    """With a 0.15 s deadline an endless SGA returns a valid tour well within a second."""
    xy = uniform(300, 1)
    t0 = time.perf_counter()
    route = plan_route(xy, params=ENDLESS, deadline_s=0.15, seed=0)
    elapsed = time.perf_counter() - t0
    assert list(range(300)) == sorted(route.order)
    assert elapsed < 1.0


def test_threading_event_cancels():
    """Setting a threading.Event stops an endless SGA early with a valid tour."""
    xy = uniform(200, 2)
    cancel = threading.Event()
    timer = threading.Timer(0.1, cancel.set)
    timer.start()
    t0 = time.perf_counter()
    route = plan_route(xy, params=ENDLESS, cancel=cancel, seed=0)
    elapsed = time.perf_counter() - t0
    timer.cancel()
    assert list(range(200)) == sorted(route.order)
    assert elapsed < 2.0


def test_multiprocessing_event_and_callable_cancel():
    """A set multiprocessing.Event or a callable returning True stop the search at once."""
    xy = uniform(150, 3)
    event = multiprocessing.Event()
    event.set()
    calls = []

    def cancel() -> bool:
        calls.append(1)
        return len(calls) > 3

    for how in (event, cancel):
        route = plan_route(xy, params=ENDLESS, cancel=how, seed=0)
        assert list(range(150)) == sorted(route.order)
        assert 0 == route.generations


def test_same_seed_same_route():
    """Two runs with the same seed give the same order."""
    xy = uniform(80, 4)
    assert plan_route(xy, seed=12).order == plan_route(xy, seed=12).order
    assert plan_route(xy, algorithm="random", seed=5).order == plan_route(xy, algorithm="random", seed=5).order


def test_nearest_neighbour_matches_a_plain_loop():
    """The vectorized NN visits points in the order a plain nearest-first loop does, end last."""
    xy = uniform(40, 6)
    order, left, cur = [3], set(range(40)) - {3, 9}, 3
    while left:
        cur = min(left, key=lambda j: (float(np.hypot(*(xy[j] - xy[cur]))), j))
        order.append(cur)
        left.remove(cur)
    assert [*order, 9] == nearest_neighbour(xy, start=3, end=9)


def test_params_from_config():
    """A [planner] section picks the preset and overrides its fields."""
    params = sga_params_from_config(PlannerConfig(preset="paper", population=20, mutation_p=0.05))
    assert replace(PAPER, population=20, mutation_p=0.05) == params
    assert DEFAULT == sga_params_from_config(PlannerConfig())


def test_a_small_problem_stops_at_its_optimum_instead_of_using_the_deadline():
    """Up to 8 free points every order is tried at the start: once the SGA holds a tour that short, no time
    can better it, so even an endless search with a minute's deadline returns the optimum at once (closed
    tour and open path alike), and one point more is searched until told as before."""
    from pathguard.planning.problem import distance_matrix, exact_optimum, make_problem

    from .exact import held_karp

    for n, closed, end in ((9, True, None), (10, False, 9), (4, True, None)):
        xy = uniform(n, 40 + n)
        t0 = time.perf_counter()
        route = plan_route(xy, start=0, end=end, closed=closed, params=ENDLESS, deadline_s=60.0, seed=1)
        assert time.perf_counter() - t0 < 10.0
        assert abs(route.length_m - held_karp(xy, start=0, end=end, closed=closed)) < 1e-6
        problem = make_problem(distance_matrix(xy), 0, end, closed)
        assert abs(exact_optimum(problem) - problem.tour_cost(problem.canonical(route.order))) < 1e-6
    assert exact_optimum(make_problem(distance_matrix(uniform(10, 1)), 0, None, True)) is None  # 9 free: searched
