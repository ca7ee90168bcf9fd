"""The tour improved for the flight ArduPlane makes of it (``planning.flown_order``), and the TPs a flight
takes without coming inside their acceptance radius ("Passed waypoint", not "Reached")."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pathguard.missions.files import load_mission
from pathguard.planning import FlownSearch, plan_route
from pathguard.planning.flown import FlyingModel, closest_approach_m, predict_flown
from pathguard.planning.flown_order import WARM_AIR, refine_flown, wider_acceptance

ACCEPT_M = 15.0
SITL_PLANE = FlyingModel(22.0, 65.0, 15.0, 0.75)  # ArduPlane SITL's plane.parm: L1 turns of ~35 m
SLOW = FlyingModel(8.0, 65.0, 15.0, 0.75)


def test_a_point_inside_the_turn_is_passed_by_a_fast_aircraft_and_reached_by_a_slow_one():
    """A 90-degree corner, then 60 m to the next point: at 8 m/s (turns of ~13 m) the aircraft is on the new
    leg long before it; at 22 m/s it is still turning and crosses the point's finish line ~35 m off."""
    wp = np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 60.0], [0.0, 60.0]])
    slow, fast = predict_flown(wp, ACCEPT_M, SLOW), predict_flown(wp, ACCEPT_M, SITL_PLANE)
    assert slow.reached.all() and slow.passed == 0
    assert fast.reached.tolist() == [True, True, False, True] and fast.passed == 1
    # the track itself says so: it never came within the acceptance radius of that point
    assert closest_approach_m(fast.track_xy, wp[2:3])[0] > 2 * ACCEPT_M
    assert closest_approach_m(slow.track_xy, wp[2:3])[0] < ACCEPT_M
    assert np.hypot(*(fast.taken_pose[2, :2] - wp[2])) > ACCEPT_M  # where it was when the point was taken


def test_closest_approach_is_the_distance_to_the_track_polyline():
    track = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    got = closest_approach_m(track, np.array([[50.0, 10.0], [130.0, 50.0], [-3.0, -4.0]]))
    assert got.tolist() == pytest.approx([10.0, 30.0, 5.0])


def _priced(xy: np.ndarray, path: list[int], model: FlyingModel, passed_cost_m: float = 0.0) -> float:
    """The flight's price: the worst of the model's air and the warmer airs."""
    flights = [predict_flown(xy[path], ACCEPT_M, replace(model, tas_ratio=model.tas_ratio * k))
               for k in (1.0, *WARM_AIR)]
    return max(f.length_m + passed_cost_m * f.passed for f in flights)


def _dense(n: int, seed: int) -> np.ndarray:
    """Home and ``n`` points ~50-80 m apart: where a 22 m/s wing cannot follow the polyline."""
    rng = np.random.default_rng(seed)
    return np.vstack([[0.0, 0.0], rng.uniform(-250.0, 250.0, size=(n, 2)) + np.array([0.0, 300.0])])


@pytest.mark.parametrize("seed", [1, 2])  # 9 of seeds 1-11 gain (4 and 7: the SGA's tour flies best as it is)
def test_the_tour_improved_for_its_flight_flies_shorter_and_keeps_every_point(seed):
    xy = _dense(24, seed)
    route = plan_route(xy, algorithm="sga", seed=seed)
    path = [*route.order, route.order[0]]
    before = predict_flown(xy[path], ACCEPT_M, SITL_PLANE)
    got = refine_flown(xy, path, SITL_PLANE, ACCEPT_M, max_rounds=1)  # one round: converged took 32 s loaded
    assert got.path[0] == got.path[-1] == 0 and sorted(got.path[:-1]) == list(range(len(xy)))
    after = predict_flown(xy[got.path], ACCEPT_M, SITL_PLANE)
    assert got.moves > 0 and got.cost_m < got.seed_cost_m
    assert after.length_m < before.length_m  # flown at the predictor's own step, as `pathguard plan` reports it
    # priced at the worst of three airs: never less than the flight in the model's own
    assert got.prediction.length_m == pytest.approx(after.length_m) and got.cost_m >= after.length_m
    assert got.cost_m == pytest.approx(_priced(xy, got.path, SITL_PLANE))


def test_a_tour_the_aircraft_flies_as_drawn_is_left_as_it_is():
    """figure6 at the paper's 10 m/s: every leg is flown within a few metres of the polyline, so no point
    wastes enough to move, and the order (and with it the divert to TP11) stays the SGA's."""
    xy = load_mission("config/missions/figure6.plan").points_xy()
    model = FlyingModel(10.0, 45.0, 15.0, 0.75)
    route = plan_route(xy, algorithm="sga", seed=1, flown=FlownSearch(model, ACCEPT_M, 5.0))
    assert route.flown_moves == 0 and route.order == route.polyline_order


def test_plan_route_gives_the_flown_search_its_budget_and_passes_on_its_order():
    xy = _dense(24, 2)
    plain = plan_route(xy, algorithm="sga", seed=2)
    flown = plan_route(xy, algorithm="sga", seed=2, flown=FlownSearch(SITL_PLANE, ACCEPT_M, 3.0))
    assert flown.polyline_order == plain.order and flown.flown_moves > 0 and flown.order != plain.order
    assert sorted(flown.order) == list(range(len(xy))) and flown.order[0] == 0
    assert flown.length_m == pytest.approx(float(np.hypot(*np.diff(flown.waypoints_xy, axis=0).T).sum()))
    # a cancel stops it with the SGA's tour, still valid
    stopped = plan_route(xy, algorithm="sga", seed=2, flown=FlownSearch(SITL_PLANE, ACCEPT_M, 30.0),
                         cancel=lambda: True)
    assert sorted(stopped.order) == list(range(len(xy)))
    # NN and obstacles are left to themselves
    assert plan_route(xy, algorithm="nn", flown=FlownSearch(SITL_PLANE, ACCEPT_M, 30.0)).polyline_order is None


def test_a_price_on_passed_tps_makes_the_search_fly_within_their_radius():
    """``passed_cost_m`` at a loop's length: the search buys overflights with flown metres, so its tour passes
    fewer TPs outside the acceptance radius than the length-only search's, at a longer flight."""
    xy = _dense(12, 1)
    route = plan_route(xy, algorithm="sga", seed=1)
    path = [*route.order, route.order[0]]
    loop_m = 2 * np.pi * SITL_PLANE.turn_radius_m()
    length_only = refine_flown(xy, path, SITL_PLANE, ACCEPT_M)
    overflying = refine_flown(xy, path, SITL_PLANE, ACCEPT_M, passed_cost_m=loop_m)
    assert overflying.prediction.passed < length_only.prediction.passed
    assert overflying.prediction.length_m > length_only.prediction.length_m
    assert overflying.cost_m == pytest.approx(_priced(xy, overflying.path, SITL_PLANE, loop_m))


def _both_ways(xy: np.ndarray, path: list[int], accept_m: float) -> list[tuple[float, int]]:
    """The closed tour's two flights at ``accept_m``: each one's length and the TPs its track leaves outside
    ACCEPT_M."""
    out = []
    for way in (path, path[::-1]):
        f = predict_flown(xy[way], accept_m, SITL_PLANE, track_every_s=0.1)
        out.append((f.length_m, int(np.count_nonzero(closest_approach_m(f.track_xy, xy[way[1:-1]]) > ACCEPT_M))))
    return out


@pytest.mark.parametrize("seed", [1, 2])
def test_a_fast_aircraft_gets_a_wider_acceptance_that_flies_less_and_leaves_no_more_tps_far_off(seed):
    """At 22 m/s with TPs 50-80 m apart, a 15 m acceptance radius makes ArduPlane turn late and swing wide past
    most TPs anyway; a wider one turns it on arcs inside the corners: the flight is shorter, and its track
    leaves no more TPs outside 15 m than the best flight at 15 m does."""
    xy = _dense(24, seed)
    route = plan_route(xy, algorithm="sga", seed=seed)
    path = [*route.order, route.order[0]]
    chosen = wider_acceptance(xy, path, SITL_PLANE, ACCEPT_M, 30.0)
    assert ACCEPT_M < chosen <= 30.0
    at_visit = _both_ways(xy, path, ACCEPT_M)
    allowed = min(outside for _, outside in at_visit)
    wider = [length for length, outside in _both_ways(xy, path, chosen) if outside <= allowed]
    assert wider and min(wider) < min(length for length, _ in at_visit)
    # never wider than allowed, and no wider where nothing wider is allowed
    assert wider_acceptance(xy, path, SITL_PLANE, ACCEPT_M, 20.0) <= 20.0
    assert wider_acceptance(xy, path, SITL_PLANE, ACCEPT_M, ACCEPT_M) == ACCEPT_M
    # plan_route flies its search at the radius chosen, and a price on passed TPs keeps the mission's
    planned = plan_route(xy, algorithm="sga", seed=seed, flown=FlownSearch(SITL_PLANE, ACCEPT_M, 1.0, 0.0, 30.0))
    assert planned.accept_m == chosen
    priced = plan_route(xy, algorithm="sga", seed=seed, flown=FlownSearch(SITL_PLANE, ACCEPT_M, 1.0, 200.0, 30.0))
    assert priced.accept_m == ACCEPT_M


def test_a_tour_flown_as_drawn_keeps_the_missions_acceptance_radius():
    """figure6 at the paper's 10 m/s flies every leg within a few metres of the polyline: a wider radius would
    only cut its corners, so the mission's stays."""
    xy = load_mission("config/missions/figure6.plan").points_xy()
    model = FlyingModel(10.0, 45.0, 15.0, 0.75)
    route = plan_route(xy, algorithm="sga", seed=1)
    assert wider_acceptance(xy, [*route.order, route.order[0]], model, ACCEPT_M, 45.0) == ACCEPT_M
    assert plan_route(xy, algorithm="sga", seed=1, flown=FlownSearch(model, ACCEPT_M, 5.0, 0.0, 45.0)).accept_m \
        == ACCEPT_M
