"""Routes around known obstacles never enter a circle, and cost their detour."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pathguard.planning import Obstacle, nearest_neighbour, plan_route, tour_length


def min_clearance(waypoints: np.ndarray, obstacles: list[Obstacle]) -> float:
    """Smallest (distance to centre - radius) over all legs and circles; negative means a crossing."""
    worst = math.inf
    for p, q in itertools.pairwise(waypoints):
        d = q - p
        for o in obstacles:
            c = np.array([o.x_m, o.y_m])
            t = 0.0 if not d.any() else float(np.clip(np.dot(c - p, d) / np.dot(d, d), 0.0, 1.0))
            worst = min(worst, float(np.hypot(*(p + t * d - c))) - o.radius_m)
    return worst


def scene(seed: int, n: int = 40, k: int = 5) -> tuple[np.ndarray, list[Obstacle]]:
    rng = np.random.default_rng(seed)
    obstacles = [Obstacle(*rng.uniform(200, 800, 2), rng.uniform(40, 120)) for _ in range(k)]
    pts = []
    while len(pts) < n:
        p = rng.uniform(0, 1000, 2)
        if all(math.hypot(p[0] - o.x_m, p[1] - o.y_m) > o.radius_m + 1.0 for o in obstacles):
            pts.append(p)
    return np.array(pts), obstacles


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("algorithm", ["sga", "nn", "random"])
def test_routes_never_cross_an_obstacle(seed, algorithm):
    """Every leg of the uploaded waypoints stays outside every obstacle circle (overlaps included)."""
    xy, obstacles = scene(seed)
    route = plan_route(xy, algorithm=algorithm, obstacles=obstacles, seed=seed)
    assert list(range(len(xy))) == sorted(route.order)
    assert min_clearance(route.waypoints_xy, obstacles) >= 0.0
    legs = np.diff(route.waypoints_xy, axis=0)
    assert route.length_m == pytest.approx(float(np.hypot(legs[:, 0], legs[:, 1]).sum()), rel=1e-9)
    assert route.order == [int(i) for i in route.point_index if i >= 0][:-1]


def test_detour_costs_tangents_and_arc():
    """Two points either side of a circle cost about the tangent-and-arc way round, both ways."""
    r, a = 100.0, 300.0
    xy = np.array([[-a, 0.0], [a, 0.0]])
    route = plan_route(xy, obstacles=[(0.0, 0.0, r)])
    tangent = math.sqrt(a * a - r * r)
    arc = r * (math.pi - 2.0 * math.acos(r / a))
    exact = 2.0 * (2.0 * tangent + arc)
    assert exact <= route.length_m <= exact * 1.01
    assert (route.point_index < 0).sum() > 0
    assert min_clearance(route.waypoints_xy, [Obstacle(0.0, 0.0, r)]) >= 0.0


def test_open_path_and_nn_with_obstacles_keep_their_ends():
    """The in-flight forms (open path to an end, NN reroute) keep their ends with obstacles known."""
    xy, obstacles = scene(9, n=25)
    route = plan_route(xy, start=4, end=0, closed=False, obstacles=obstacles, seed=1)
    assert (4, 0) == (route.order[0], route.order[-1])
    assert min_clearance(route.waypoints_xy, obstacles) >= 0.0
    nn = nearest_neighbour(xy, start=4, end=0, obstacles=obstacles)
    assert (4, 0) == (nn[0], nn[-1])
    assert tour_length(xy, route.order, closed=False, obstacles=obstacles) == pytest.approx(route.length_m)


def test_point_inside_an_obstacle_is_refused():
    """A point inside an obstacle circle is a ValueError naming the point and the obstacle."""
    with pytest.raises(ValueError, match=r"point 1 .* inside obstacle 0"):
        plan_route([(0, 0), (10, 10), (100, 0)], obstacles=[Obstacle(12.0, 12.0, 5.0)])


def test_bad_obstacles_are_refused():
    """A negative radius or a malformed tuple is a ValueError."""
    with pytest.raises(ValueError, match="radius must be positive"):
        plan_route([(0, 0), (1, 1), (5, 0)], obstacles=[(3, 3, -1)])
    with pytest.raises(ValueError, match=r"obstacle 0 must be"):
        plan_route([(0, 0), (1, 1), (5, 0)], obstacles=[(3, 3)])


def test_the_corner_graph_is_shared_between_plans_over_the_same_obstacles_and_cannot_be_changed():
    """A reroute plans twice over the same obstacles: the second reuses the first's corner graph
    (read-only, so one plan cannot corrupt the next), and the routes match a fresh computation."""
    from pathguard.planning.obstacles import DetourGraph, _corner_graph

    xy, obstacles = scene(3)
    _corner_graph.cache_clear()
    first = plan_route(xy, algorithm="nn", obstacles=obstacles)
    second = plan_route(xy, algorithm="nn", obstacles=[(o.x_m, o.y_m, o.radius_m) for o in obstacles])
    info = _corner_graph.cache_info()
    assert (1, 1) == (info.misses, info.hits)
    np.testing.assert_array_equal(first.waypoints_xy, second.waypoints_xy)
    graph = DetourGraph(tuple(obstacles))
    with pytest.raises(ValueError):
        graph.corner_dist[0, 0] = 1.0
    _corner_graph.cache_clear()
    np.testing.assert_array_equal(first.waypoints_xy, plan_route(xy, algorithm="nn", obstacles=obstacles).waypoints_xy)


def test_a_given_route_keeps_its_order_and_goes_round_obstacles():
    """``algorithm="given"`` (a resume route checked for its flight) flies the points as listed,
    start first and end last, and still goes round every obstacle; nearest neighbour would not keep it."""
    xy, obstacles = scene(3, n=12)
    end = len(xy) - 1
    given = plan_route(xy, start=0, end=end, closed=False, algorithm="given", obstacles=obstacles)
    nn = plan_route(xy, start=0, end=end, closed=False, algorithm="nn", obstacles=obstacles)
    assert given.order == list(range(len(xy))) != nn.order
    assert [int(i) for i in given.point_index if i >= 0] == given.order
    assert min_clearance(given.waypoints_xy, obstacles) >= 0.0
    assert (given.point_index < 0).any()  # the scene's obstacles lie across some of the given legs
    for start, end_ in ((1, end), (0, end - 1)):
        with pytest.raises(ValueError, match="given order"):
            plan_route(xy, start=start, end=end_, closed=False, algorithm="given")
