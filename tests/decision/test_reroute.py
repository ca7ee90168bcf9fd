"""The NN reroute's geometry: side choice and temporary TPs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pathguard.decision.reroute import away_side, plan_reroute, side_of, temporary_tps


def segment_distance(p, a, b):
    p, a, b = map(np.asarray, (p, a, b))
    t = np.clip(np.dot(p - a, b - a) / max(1e-12, np.dot(b - a, b - a)), 0, 1)
    return float(np.hypot(*(a + t * (b - a) - p)))


def test_side_of_heading():
    """A point east of a north-bound aircraft is on its right, west on its left."""
    assert "right" == side_of((0, 0), 0.0, (10, 5))
    assert "left" == side_of((0, 0), 0.0, (-10, 5))
    assert "left" == side_of((0, 0), 90.0, (5, 10))


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("heading", [0.0, 37.0, 180.0, 270.0])
def test_temporary_tps_pass_outside_the_obstacle_on_the_side(side, heading):
    """The legs aircraft -> temp 1 -> temp 2 stay outside the inflated obstacle, on the chosen side."""
    h = np.radians(heading)
    pos = np.array([0.0, 0.0])
    circle = (40 * np.sin(h), 40 * np.cos(h), 25.0)
    temp = temporary_tps(pos, heading, circle, side, 30.0)
    centre = np.array(circle[:2])
    for a, b in ((pos, temp[0]), (temp[0], temp[1])):
        assert segment_distance(centre, a, b) > circle[2]
    assert {side} == {side_of(pos, heading, t) for t in temp}


def test_figure6_rejoins_at_the_nearest_tp_on_that_side():
    """With both sides clear the side is toward the nearest TP, and the route rejoins there."""
    remaining = np.array([[-150.0, 200.0], [-100.0, 500.0], [120.0, 150.0]])  # TP 1, TP 6, TP 11
    r = plan_reroute((0.0, 60.0), 0.0, (0.0, 100.0, 25.0), remaining, None, 30.0)
    assert "right" == r.side
    assert 2 == r.next_tp
    r = plan_reroute((0.0, 60.0), 0.0, (0.0, 100.0, 25.0), remaining, "left", 30.0)
    assert ("left", 0) == (r.side, r.next_tp)


def test_tp_behind_the_obstacle_is_passed_over():
    """The nearest TP whose leg crosses the obstacle is not the one NN rejoins at (Figure 6: TP 11, not TP 1)."""
    remaining = np.array([[150.0, 107.0], [260.0, 400.0], [-150.0, 107.0]])  # TP 1 behind, TP 2, TP 11
    pos, circle = (100.0, 71.0), (122.0, 87.0, 25.0)
    r = plan_reroute(pos, 54.5, circle, remaining, None, 60.0)
    assert (2, "left") == (r.next_tp, r.side)


@pytest.mark.parametrize(("home", "side"), [((-150.0, 60.0), "right"), ((150.0, 60.0), "left")])
def test_with_no_tp_left_the_turn_is_toward_home_and_not_round_to_the_far_side(home, side):
    """The last TP taken flying south, a wall 45 m on (bench avoid seed 2): Home lies behind, so the
    turn goes toward it and stops abreast of the face; it does not fly round to the wall's far side
    (its second point) and back. Home beyond the obstacle keeps the way round it."""
    pos, circle = np.array([0.0, 0.0]), (0.0, -45.0 - 25.0, 40.0)
    r = plan_reroute(pos, 180.0, circle, np.empty((0, 2)), None, 30.0, home_xy=home)
    assert (side, -1, 1) == (r.side, r.next_tp, len(r.temporary_xy))
    assert r.temporary_xy[0][1] > circle[1] + circle[2] - 35.0  # short of the obstacle's near half
    assert segment_distance(circle[:2], r.temporary_xy[0], home) > circle[2]
    beyond = plan_reroute(pos, 180.0, circle, np.empty((0, 2)), None, 30.0, home_xy=(0.0, -115.0))
    assert 2 == len(beyond.temporary_xy)
    assert segment_distance(circle[:2], beyond.temporary_xy[1], (0.0, -115.0)) > circle[2]


@pytest.mark.parametrize("side", ["left", "right"])
def test_the_first_temporary_tp_stays_short_of_the_face_seen(side):
    """One return says nothing of how far a face runs to the side: the turn toward the first temporary TP
    must not cross where that face would stand (a wall across the leg, seen 38 m ahead), so the point lies
    no further ahead than the face less the margin; unbounded, it lies abreast of the circle's near half."""
    pos, circle = np.array([0.0, 0.0]), (0.0, 48.0, 25.0)  # the first hit's circle: the face 38 m ahead
    free = temporary_tps(pos, 0.0, circle, side, 60.0)
    bound = temporary_tps(pos, 0.0, circle, side, 60.0, face_m=38.0 - 15.0)
    assert 35.5 == pytest.approx(free[0][1])
    assert 23.0 == pytest.approx(bound[0][1])
    assert bound[0][0] == pytest.approx(free[0][0]) and abs(bound[0][0]) == pytest.approx(85.0)
    assert {side} == {side_of(pos, 0.0, t) for t in bound}
    # Close in (face nearer than the margin) the point is abreast of the aircraft, never behind it.
    assert 0.0 == pytest.approx(temporary_tps(pos, 0.0, circle, side, 60.0, face_m=-4.0)[0][1])


def test_in_a_crosswind_the_detour_is_laid_out_square_to_the_track_not_to_the_crabbed_nose():
    """Flying north over the ground with the nose 22 degrees left (a crosswind from the west), the head beam
    meets a wall across the track (y = 90) at 39 m. Laid out square to the beam, the first temporary TP's
    sideways step of 85 m climbs 32 m up the beam's tilted square and lands past the wall; square to the
    track it stays short of the wall's face, by more than the safety radius."""
    pos, wall_y = np.array([0.0, 48.0]), 90.0
    nose = np.array([-math.sin(math.radians(22.0)), math.cos(math.radians(22.0))])
    hit = pos + nose * ((wall_y - pos[1]) / nose[1])
    centre = hit + nose * 10.0  # the map's first circle: the nominal radius behind the face seen
    circle = (float(centre[0]), float(centre[1]), 25.0)
    beam = temporary_tps(pos, -22.0, circle, "right", 60.0, face_m=float(np.hypot(*(hit - pos))) - 15.0)
    # the face's distance along the track: the circle's centre less its 10 m radius, less the safety radius
    track = temporary_tps(pos, -22.0, circle, "right", 60.0, face_m=float(centre[1] - pos[1]) - 10.0 - 15.0,
                          course=np.array([0.0, 1.0]))
    assert beam[0][1] > wall_y  # past the face: the turn toward it crosses the wall
    assert track[0][1] < wall_y - 15.0
    assert track[0][0] - pos[0] >= 60.0  # and still well out to the side taken


def test_a_track_that_passes_beside_an_obstacle_turns_away_from_it_and_one_on_it_leaves_the_side_open():
    """Flying north, a mast 14 m ahead and 12 m to the left (bench avoid seed 5: leaving a TP 25 m from a
    mast): the track misses its 4 m body, so turning right clears it and turning left crosses it. A tower
    on the track (figure6's, a metre off the line) says nothing: the route's TP decides."""
    north = np.array([0.0, 1.0])
    assert "right" == away_side((0.0, 0.0), north, (-12.0, 14.0), 4.0)
    assert "left" == away_side((0.0, 0.0), north, (12.0, 14.0), 4.0)
    assert away_side((0.0, 0.0), north, (1.0, 40.0), 10.0) is None
    east = np.array([1.0, 0.0])
    assert "left" == away_side((0.0, 0.0), east, (20.0, -15.0), 4.0)  # right of an east-bound track
