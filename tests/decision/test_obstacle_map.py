"""Obstacle localization, merging and ageing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pathguard.decision.obstacle_map import ObstacleMap, body_direction_enu


@pytest.mark.parametrize(
    ("az", "el", "roll", "pitch", "yaw", "expected"),
    [
        (0, 0, 0, 0, 0, (0, 1, 0)),  # nose north
        (0, 0, 0, 0, 90, (1, 0, 0)),  # nose east
        (90, 0, 0, 0, 0, (1, 0, 0)),  # right wing while heading north
        (-90, 0, 0, 0, 90, (0, 1, 0)),  # left wing while heading east points north
        (0, 90, 0, 0, 0, (0, 0, 1)),  # straight up
        (0, 0, 0, 30, 0, (0, math.cos(math.radians(30)), 0.5)),  # nose pitched up 30
        (90, 0, 30, 0, 0, (math.cos(math.radians(30)), 0, -0.5)),  # right wing dips in a right bank
    ],
)
def test_body_directions_rotate_into_enu(az, el, roll, pitch, yaw, expected):
    """Sector directions rotate from body frame to ENU by roll, pitch and yaw."""
    assert np.allclose(expected, body_direction_enu(az, el, roll, pitch, yaw), atol=1e-9)


def test_hits_on_one_wall_merge_into_one_obstacle():
    """Returns from the same surface merge; the obstacle sits behind the surface seen."""
    m = ObstacleMap(nominal_radius_m=10.0, merge_m=15.0)
    north = np.array([0.0, 1.0, 0.0])
    _, new = m.add_hit((0, 0, 50), north, 20.0, 1.0)
    assert new
    for i in range(10):
        _, new = m.add_hit((i * 0.5, 1.0, 50), north, 19.0, 1.0 + i * 0.01)
        assert not new
    assert 1 == len(m.obstacles)
    o = m.obstacles[0]
    assert 30.0 == pytest.approx(o.y_m, abs=1.5)
    assert o.radius_m >= 10.0
    assert 11 == o.n_hits


def test_far_hits_make_separate_obstacles_and_age_out():
    """A hit far from known obstacles is a new one; unseen obstacles expire after the TTL."""
    m = ObstacleMap(ttl_s=5.0)
    m.add_hit((0, 0, 50), (0, 1, 0), 20.0, 0.0)
    m.add_hit((200, 0, 50), (0, 1, 0), 20.0, 3.0)
    assert 2 == len(m.obstacles)
    gone = m.expire(6.0)
    assert [1] == [o.id for o in gone]
    assert [2] == [o.id for o in m.obstacles]
    assert [(200.0, 30.0, 25.0)] == [tuple(round(v, 6) for v in c) for c in m.circles(15.0)]


def test_a_wall_swept_along_its_face_becomes_a_chain_of_circles_not_one():
    """Hits along a 160 m wall: no circle grows past max_radius_m, and together they cover the face."""
    m = ObstacleMap(nominal_radius_m=10.0, merge_m=15.0, max_radius_m=20.0)
    north = np.array([0.0, 1.0, 0.0])
    face = [(x, 100.0) for x in np.arange(-80.0, 80.5, 2.0)]
    for i, (x, _) in enumerate(face):
        m.add_hit((x, 70.0, 50.0), north, 30.0, float(i))
    assert len(m.obstacles) >= 4
    assert all(o.radius_m <= 20.0 + 1e-9 for o in m.obstacles)
    for x, y in face:  # every point of the face lies within some circle (+ the merge distance)
        assert min(o.surface_distance(x, y) for o in m.obstacles) < 15.0, (x, y)


def test_an_obstacle_seen_at_altitude_h_stands_from_the_ground_to_h_plus_the_margin():
    m = ObstacleMap(vertical_margin_m=12.0)
    o, _ = m.add_hit((0, 0, 37.0), (0, 1, 0), 20.0, 0.0)
    assert (0.0, 49.0) == (o.base_m, o.top_m)
    # Seen from above (the down beam on its roof), the top is where the beam met it.
    roof, _ = m.add_hit((300, 0, 60.0), (0, 0.7071, -0.7071), 10.0, 1.0, from_above=True)
    assert roof.top_m == pytest.approx(60.0 - 7.071, abs=0.01)


def test_a_keep_out_never_shrinks_when_new_hits_fall_inside_it():
    m = ObstacleMap(nominal_radius_m=10.0)
    north = np.array([0.0, 1.0, 0.0])
    o, _ = m.add_hit((0, 0, 50), north, 20.0, 0.0)
    o, _ = m.add_hit((8, 0, 50), north, 20.0, 0.1)  # widens it
    r = o.radius_m
    for i in range(20):  # returns from inside the kept-out circle refresh it and leave its shape
        m.add_hit((0, 5, 50), north, 20.0, 0.2 + i)
    assert o.radius_m == pytest.approx(r) and 22 == o.n_hits
