"""Routes checked by flying them (``planning.flyable``): a TP beside an obstacle with a hairpin after it
gets guide points that turn the aircraft away, a route that already flies clear is left as it is."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from pathguard.planning import flyable, plan_route
from pathguard.planning.flown import FlyingModel, TurnFirst, predict_flown
from pathguard.planning.flyable import RouteCheck, make_flyable

ACCEPT_M = 15.0
SAFETY_M = 15.0
X8 = FlyingModel(10.0, 45.0, 15.0, 0.75)  # turns of ~16 m
SITL_PLANE = FlyingModel(22.0, 65.0, 15.0, 0.75)  # turns of ~35 m

# A mast 2 m wide mapped as a 12 m circle, 31 m from TP A on the leg into it; the route then goes
# back the way it came, to B far behind, past the mast's far side: a hairpin at A, beside the mast.
MAST = (0.0, 0.0, 12.0)
A = np.array([19.2, -24.3])
B = np.array([-620.0, 678.0])
START = np.array([-40.0, -80.0])  # flying north-east toward A, south of the mast


def _route(point_b: np.ndarray = B) -> tuple[np.ndarray, np.ndarray]:
    """The planner's route A -> B round the mast (its keep-out narrowed to leave A outside, as the decision's is)."""
    pts = np.vstack([A, point_b])
    radius = min(MAST[2] + SAFETY_M + ACCEPT_M, float(np.hypot(*A)) - 1.0)
    r = plan_route(pts, start=0, end=1, closed=False, algorithm="nn", obstacles=[(MAST[0], MAST[1], radius)])
    return r.waypoints_xy, r.point_index


def _clearance(points: np.ndarray, model: FlyingModel) -> float:
    """How close the flight of ``points`` (from START, toward A) comes to the mast's mapped edge, flown at
    the predictor's own step, once it is past A."""
    heading = math.atan2(*(A - START)[::-1])
    pred = predict_flown(np.vstack([START, points]), ACCEPT_M, model, start_heading_rad=heading, dt_s=0.05,
                         track_every_s=0.05)
    track = pred.track_xy
    return float(np.hypot(*(track[:, :2] - np.array(MAST[:2])).T).min() - MAST[2])


def _check(model: FlyingModel) -> RouteCheck:
    return RouteCheck(model, ACCEPT_M, SAFETY_M, start_xy=tuple(START),
                      start_heading_rad=math.atan2(*(A - START)[::-1]), budget_s=2.0)


def test_a_hairpin_beside_a_mast_gets_guide_points_that_fly_it_clear():
    xy, index = _route()
    before = _clearance(xy, X8)
    assert before < 0.0  # the polyline clears the keep-out; the turn at A swings through the mast itself
    got = make_flyable(xy, index, [MAST], _check(X8))
    assert got.guides >= 1 and not got.conflict
    # points are only added: the TPs are all there, in order, and the guides are marked as detour points
    assert got.point_index[got.point_index >= 0].tolist() == index[index >= 0].tolist()
    assert (got.point_index == -1).sum() == (index == -1).sum() + got.guides
    after = _clearance(got.waypoints_xy, X8)
    # flown again at a finer step than the check's: clear of the mapped edge by nearly the safety radius
    assert after > SAFETY_M - 3.0, after
    assert got.clearance_m > -1.0


def test_a_route_that_flies_clear_is_left_as_it_is():
    b = np.array([400.0, 160.0])  # on from A away from the mast: no hairpin
    xy, index = _route(b)
    got = make_flyable(xy, index, [MAST], _check(X8))
    assert got.guides == 0 and not got.conflict
    assert np.array_equal(got.waypoints_xy, xy) and got.clearance_m > 0.0


def test_the_lead_already_flying_is_not_changed():
    """A temporary TP (the NN detour in force) whose own leg crosses the keep-out: not the route's to change,
    nor the route's conflict (the route after it flies clear)."""
    xy, index = _route(np.array([400.0, 160.0]))
    check = RouteCheck(X8, ACCEPT_M, SAFETY_M, start_xy=(-60.0, 0.0), start_heading_rad=0.0,
                       lead_xy=((60.0, 0.0),), budget_s=2.0)
    got = make_flyable(xy, index, [MAST], check)
    assert not got.conflict
    # the route's own points are kept in order; guide points may be added after the lead, never before it
    assert got.point_index[got.point_index >= 0].tolist() == index[index >= 0].tolist()
    assert np.array_equal(got.waypoints_xy[0], xy[0])


def test_a_hairpin_after_a_lead_that_crosses_the_keep_out_still_gets_its_guide_points():
    """The lead (flying in the keep-out, 8 m from the mast's edge) does not hide the route's own hairpin at A
    after it: the route is still checked and guided clear."""
    xy, index = _route()
    start, lead, heading = (-40.0, 10.0), ((40.0, -60.0),), -0.8
    got = make_flyable(xy, index, [MAST], RouteCheck(X8, ACCEPT_M, SAFETY_M, start_xy=start, start_heading_rad=heading,
                                                     lead_xy=lead, budget_s=2.0))
    assert got.guides >= 1 and not got.conflict
    pred = predict_flown(np.vstack([start, *lead, got.waypoints_xy]), ACCEPT_M, X8, start_heading_rad=heading,
                         dt_s=0.05, track_every_s=0.05)
    track = pred.track_xy[:, :2]
    edge = np.hypot(*(track - np.array(MAST[:2])).T) - MAST[2]
    flown = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(track, axis=0).T))])
    assert edge[flown <= pred.taken_m[1]].min() < SAFETY_M  # the lead is in the keep-out
    assert edge[flown > pred.taken_m[1]].min() > SAFETY_M - 3.0  # the route after it keeps the margin


def test_at_22_m_s_what_the_check_passes_flies_clear():
    """SITL's plane (turns of ~35 m) on the same route: the check's verdict holds when flown at a finer step."""
    xy, index = _route()
    got = make_flyable(xy, index, [MAST], _check(SITL_PLANE))
    assert not got.conflict
    assert _clearance(got.waypoints_xy, SITL_PLANE) > SAFETY_M - 5.0


# figure6's last turn as the worker planned it in a flight: TP2 -> TP1 (its aim, beside the tower) -> the arc
# round the tower's north side -> Home. TP1 is 24 m from the tower's mapped edge, its acceptance radius 15 m.
TOWER = (121.48, 86.24, 10.85)
LAST_LEGS = np.array([[259.8, 400.0], [155.2, 111.02], [150.61, 115.38], [142.08, 121.93], [132.14, 126.05],
                      [121.48, 127.45], [110.81, 126.05], [100.87, 121.93], [92.34, 115.38], [0.0, 0.0]])
LAST_INDEX = np.array([0, 1, -1, -1, -1, -1, -1, -1, -1, 2])
HEAD_BLOCK_M = 37.2  # the head's block distance at 10 m/s with the 40 m LIDAR


def _nose_on_tower_m(points: np.ndarray) -> float:
    """The nearest the nose (along the track, flown at a fine step from the first point) meets the tower's
    mapped body ahead, inf if it never does within 2 block distances."""
    heading = math.atan2(*(points[1] - points[0])[::-1])
    track = predict_flown(points, ACCEPT_M, X8, start_heading_rad=heading, dt_s=0.05, track_every_s=0.05).track_xy
    u = np.diff(track, axis=0)
    u /= np.maximum(np.hypot(*u.T), 1e-9)[:, None]
    c = np.array(TOWER[:2]) - track[:-1]
    along = (c * u).sum(axis=1)
    half = TOWER[2] ** 2 - ((c ** 2).sum(axis=1) - along ** 2)
    entry = np.where((half > 0) & (along > 0), along - np.sqrt(np.maximum(half, 0.0)), np.inf)
    return float(entry.min())


def test_a_turn_that_swings_the_nose_onto_an_obstacle_inside_the_block_distance_gets_guide_points():
    """The turn after TP1 keeps the tower's keep-out (the polyline and the flight both clear it), but swings the
    nose across the tower 30 m off: the head beam blocks there and the reflex breaks the route off. Checked with
    the head's block distance, the route gets a guide point that brings the aircraft to TP1 so the turn after it
    points away from the tower."""
    start = math.atan2(*(LAST_LEGS[1] - LAST_LEGS[0])[::-1])
    blind = RouteCheck(X8, ACCEPT_M, SAFETY_M, start_heading_rad=start, horizon_m=math.inf, budget_s=2.0)
    assert _nose_on_tower_m(LAST_LEGS) < HEAD_BLOCK_M
    got = make_flyable(LAST_LEGS, LAST_INDEX, [TOWER], blind)
    assert got.guides == 0 and not got.conflict and got.clearance_m >= 0.0  # the keep-out alone passes it
    seeing = replace(blind, sight_m=HEAD_BLOCK_M)
    got = make_flyable(LAST_LEGS, LAST_INDEX, [TOWER], seeing)
    assert got.guides >= 1 and not got.conflict
    assert got.point_index[got.point_index >= 0].tolist() == [0, 1, 2]
    assert _nose_on_tower_m(got.waypoints_xy) > HEAD_BLOCK_M


def test_the_whole_route_is_flown_when_its_horizon_is_unbounded():
    """The same last turn after 1.5 km of legs: the default horizon (1 km) never reaches it; an unbounded
    one does."""
    far = np.vstack([[259.8, 1900.0], LAST_LEGS])
    index = np.concatenate([[0], LAST_INDEX + (LAST_INDEX >= 0)])
    start = math.atan2(*(far[1] - far[0])[::-1])
    near = RouteCheck(X8, ACCEPT_M, SAFETY_M, start_heading_rad=start, sight_m=HEAD_BLOCK_M, budget_s=2.0)
    assert make_flyable(far, index, [TOWER], near).guides == 0
    assert make_flyable(far, index, [TOWER], replace(near, horizon_m=math.inf)).guides >= 1


# SITL's mast_near_tp replanned on a loaded CI worker: after the NN detour east of the mast, TP2, then TP1's
# aim 41 m north of the mast, the planner's arc round its keep-out, TP3 and Home; 11.1 m/s with the 35.7 deg
# that stall prevention leaves (turns of ~18 m), the reflex's right turn first.
LOADED_ROUTE = np.array([[300.0, 400.0], [-0.2, 414.5], [10.8, 412.4], [20.5, 408.4], [28.9, 402.0], [35.3, 393.6],
                         [300.0, 0.0], [0.0, 0.0]])
LOADED_INDEX = np.array([0, 1, -1, -1, -1, -1, 2, 3])
LOADED_MAST = (0.34, 373.46, 10.0)
LOADED_CHECK = RouteCheck(FlyingModel(11.1, 35.745, 15.0, 0.75, 1.0311), ACCEPT_M, SAFETY_M,
                          start_xy=(0.26, 333.01), start_heading_rad=1.5493, start_roll_rad=0.0519,
                          turn_first=TurnFirst((18.137, 324.209), 17.873, True), lead_xy=((85.3, 348.35),),
                          wind_en=(-0.27, 0.62), horizon_m=math.inf, sight_m=41.92)


class _SlowClock:
    """``time.perf_counter`` of a machine ``factor`` times slower: its seconds pass that much sooner."""

    def __init__(self, factor: float) -> None:
        self.factor, self.t0 = factor, time.perf_counter()

    def perf_counter(self) -> float:
        return self.t0 + (time.perf_counter() - self.t0) * self.factor


def test_a_loaded_machine_finds_the_same_guide_points_later_not_worse_ones_sooner(monkeypatch):
    """The hairpin after TP1 swings the flight into the mast's keep-out and the nose onto it. The search flies
    every candidate before it picks one, so a machine 4 times slower picks the same guide point (a search cut at
    its former 0.3 s there kept a flight 42 m into the keep-out, and ArduPlane passed the mast by 4-8 m)."""
    route = (LOADED_ROUTE, LOADED_INDEX, [LOADED_MAST])
    unhurried = make_flyable(*route, LOADED_CHECK)
    assert unhurried.guides >= 1 and not unhurried.conflict and unhurried.clearance_m > 0.0
    monkeypatch.setattr(flyable, "time", _SlowClock(4.0))
    loaded = make_flyable(*route, LOADED_CHECK)
    assert not loaded.conflict and not loaded.cut_short
    assert loaded.waypoints_xy.tolist() == unhurried.waypoints_xy.tolist()


def test_a_search_stopped_by_its_cap_says_so():
    got = make_flyable(LOADED_ROUTE, LOADED_INDEX, [LOADED_MAST], replace(LOADED_CHECK, budget_s=0.0))
    assert (True, True, 0) == (got.conflict, got.cut_short, got.guides)
