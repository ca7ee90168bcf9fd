"""A reroute's legs round every known obstacle: the hop to the committed TP clears the inflated
obstacle, a TP inside an obstacle's margin narrows it (and one nearly inside it is reported once),
and nearest neighbour on from the committed TP flies that TP first."""

from __future__ import annotations

import itertools

import numpy as np

from pathguard.configuration import Config
from pathguard.decision.obstacle_map import ObstacleMap
from pathguard.decision.reroute import Reroute
from pathguard.decision.route_legs import RouteLegs
from pathguard.planning import plan_route
from pathguard.report.events import EventLog

TPS = np.array([[0.0, 400.0], [300.0, 400.0], [300.0, 0.0]])


def with_obstacles(*circles: tuple[float, float, float]) -> tuple[RouteLegs, EventLog]:
    obstacles, events = ObstacleMap(), EventLog()
    obstacles.restore([{"id": i, "x_m": x, "y_m": y, "radius_m": r, "base_m": 0.0, "top_m": 150.0}
                       for i, (x, y, r) in enumerate(circles, start=1)], 0.0)
    return RouteLegs(Config(), TPS, obstacles, events), events


def clearance(points: np.ndarray, x: float, y: float) -> float:
    """The least distance of the polyline through ``points`` (sampled every metre) from (x, y)."""
    out = np.inf
    for a, b in itertools.pairwise(points):
        k = max(2, int(np.hypot(*(b - a))) + 1)
        line = a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)
        out = min(out, float(np.min(np.hypot(line[:, 0] - x, line[:, 1] - y))))
    return out


def test_the_hop_to_the_tp_goes_round_the_obstacle_and_a_clear_leg_has_none() -> None:
    legs, _ = with_obstacles((0.0, 200.0, 10.0))
    start = np.array([0.0, 0.0])
    hop = legs.hop(start, 0)
    assert hop and all("detour" == leg.role for leg in hop)
    path = np.vstack([start, [leg.xy for leg in hop], TPS[0]])
    cfg = Config()
    assert clearance(path, 0.0, 200.0) >= 10.0 + cfg.avoidance.safety_radius_m - 0.5
    assert [] == legs.hop(np.array([300.0, 200.0]), 2)  # nothing between: straight there


def test_a_point_inside_an_obstacles_margin_narrows_it_to_the_body_and_inside_the_body_past_it_reported() -> None:
    """The aircraft (or Home) in a keep-out narrows it so a route can start there, down to the body; a point in
    what was guessed of the body (the map's 10 m behind a return) narrows it past the body, and is reported:
    a reroute from there must still be planned (the detour graph refuses a point inside a circle)."""
    legs, events = with_obstacles((0.0, 380.0, 10.0), (300.0, 200.0, 10.0))
    (near_point, other) = legs.circles(TPS)
    assert near_point[2] < 20.0 - 1.0 + 1e-9  # shrunk to leave the point (20 m away) outside
    cfg = Config()
    assert other[2] == 10.0 + cfg.avoidance.safety_radius_m + cfg.mission.acceptance_radius_m
    assert [] == events.of_kind("point_inside_obstacle")  # 10 m of margin left round it: not reported
    close, events = with_obstacles((0.0, 388.0, 10.0))
    close.circles(TPS)
    close.circles(TPS)
    assert 1 == len(events.of_kind("point_inside_obstacle"))
    edge, _ = with_obstacles((0.0, 389.0, 10.0))  # 11 m away: the body's 10 m stand
    assert 10.0 == edge.circles(TPS)[0][2]
    inside, events = with_obstacles((0.0, 395.0, 10.0))  # the point within the obstacle's guessed body
    assert 4.0 == inside.circles(TPS)[0][2]
    assert 1 == len(events.of_kind("point_inside_obstacle"))


def test_a_tp_inside_a_keep_out_is_flown_to_the_nearest_point_outside_it_and_told_once() -> None:
    cfg = Config()
    keep = 10.0 + cfg.avoidance.safety_radius_m + cfg.mission.acceptance_radius_m
    legs, events = with_obstacles((0.0, 380.0, 10.0))  # TP1 (0, 400) 10 m from the edge
    aims = legs.aims()
    assert np.allclose(aims[0], [0.0, 380.0 + keep + 1.0])  # straight out, as close as the margin allows
    assert np.array_equal(aims[1:], TPS[1:])
    legs.aims()
    (told,) = events.of_kind("tp_aim_moved")
    assert ("TP1", 1, 10.0, keep + 1.0 - 10.0) == (told["tp"], told["obstacle"], told["tp_clearance_m"],
                                                   told["aim_clearance_m"])
    assert abs(told["moved_m"] - (keep + 1.0 - 20.0)) < 0.05
    # Two keep-outs overlapping over the TP: the aim is outside both, the nearest such point.
    pair, _ = with_obstacles((-15.0, 395.0, 10.0), (15.0, 395.0, 10.0))
    aim = pair.aims()[0]
    assert min(np.hypot(aim[0] - x, aim[1] - 395.0) for x in (-15.0, 15.0)) >= keep + 1.0 - 1e-6
    assert np.hypot(*(aim - TPS[0])) < keep + 5.0
    # The hop to that TP ends at its aim and keeps the obstacle's margin all the way.
    start = np.array([0.0, 200.0])
    hop = legs.hop(start, 0)
    path = np.vstack([start, [leg.xy for leg in hop], aims[0]]) if hop else np.vstack([start, aims[0]])
    assert clearance(path, 0.0, 380.0) >= 10.0 + cfg.avoidance.safety_radius_m - 0.5


def test_nearest_neighbour_on_flies_the_committed_tp_first() -> None:
    legs, _ = with_obstacles()
    rr = Reroute("right", np.array([[50.0, 100.0]]), next_tp=2)  # committed to TP3 of the three remaining
    route = legs.nn_on(rr, [0, 1, 2], legs.detour(rr, [0, 1, 2]))
    assert ["temp", "tp", "tp", "tp"] == [leg.role for leg in route]
    assert [2, 1, 0] == [leg.tp for leg in route if leg.role == "tp"]


def test_a_given_route_comes_back_as_its_own_legs_with_the_detours_added_between() -> None:
    """The flight check of a resume route keeps its legs (temporary TPs, detours, TPs, in order) and
    only adds the points the planner put between them."""
    from pathguard.decision.active_route import Leg

    legs, _ = with_obstacles((150.0, 400.0, 10.0))
    given = [Leg("temp", (-40.0, 420.0)), Leg("tp", (0.0, 400.0), 0), Leg("tp", (300.0, 400.0), 1),
             Leg("detour", (320.0, 200.0)), Leg("tp", (300.0, 0.0), 2)]
    pos = np.array([-60.0, 380.0])
    points = legs.given_points(pos, given)
    assert points.tolist() == [pos.tolist(), *[list(leg.xy) for leg in given], [0.0, 0.0]]
    route = plan_route(points, start=0, end=len(points) - 1, closed=False, algorithm="given",
                       obstacles=legs.circles(points))
    back = legs.given_legs(route.waypoints_xy, route.point_index, given)
    assert [leg for leg in back if leg.role != "detour" or leg in given] == given
    added = [leg for leg in back if leg not in given]
    assert added and all("detour" == leg.role for leg in added)  # round the obstacle between TP1 and TP2
    assert back.index(given[1]) < back.index(added[0]) < back.index(given[2])
    assert clearance(np.vstack([pos, [leg.xy for leg in back], [0.0, 0.0]]), 150.0, 400.0) >= 10.0
