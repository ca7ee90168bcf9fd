"""Dubins paths against closed-form cases, and every word's pieces flown back to the end pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pathguard.planning.dubins import dubins_length, dubins_path, leg_lengths, path_length, sample_path

R = 35.0  # SITL's plane at 22 m/s (NAVL1_PERIOD 15)


@pytest.mark.parametrize(("end", "expected", "word"), [
    ((300.0, 0.0, 0.0), 300.0, "LSL"),  # straight on (any S word with empty arcs)
    ((R, R, math.pi / 2), math.pi * R / 2, "LSL"),  # a quarter circle left
    ((R, -R, -math.pi / 2), math.pi * R / 2, "RSR"),  # and right
    ((0.0, 2 * R, math.pi), math.pi * R, "LSL"),  # a U-turn onto the parallel line 2R to the left
    ((2 * R, 2 * R, 0.0), math.pi * R, "LSR"),  # an S-bend: a quarter left, a quarter right
])
def test_closed_form_cases(end, expected, word):
    assert expected == pytest.approx(float(dubins_length(0.0, 0.0, 0.0, *end, R)), abs=1e-6)
    path = dubins_path((0.0, 0.0, 0.0), end, R)
    assert path.word == word or path.pieces_m[1] < 1e-6 or path.pieces_m[0] + path.pieces_m[2] < 1e-6


def test_a_point_just_behind_takes_a_loop():
    """Back to the start's own heading 1 m behind: a loop, no shorter than most of a circle and no longer than
    a full one and the metre."""
    path = dubins_path((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), R)
    assert path.word in ("RLR", "LRL", "LSL", "RSR")
    assert 2 * math.pi * R * 0.9 < path.length_m <= 2 * math.pi * R + 1.0 + 1e-6


def test_every_shortest_path_flown_piece_by_piece_ends_at_the_end_pose():
    """Random pose pairs near and far (down to a fraction of the radius): the chosen word's pieces, flown,
    end where asked at the heading asked, and the length is never shorter than the straight line."""
    rng = np.random.default_rng(3)
    words = set()
    for _ in range(400):
        start = (*rng.uniform(-50, 50, 2), rng.uniform(-math.pi, math.pi))
        end = (*rng.uniform(-150, 150, 2), rng.uniform(-math.pi, math.pi))
        path = dubins_path(start, end, R)
        words.add(path.word)
        flown = sample_path(start, path, R, step_m=0.5)
        assert np.hypot(*(flown[-1, :2] - end[:2])) < 1e-6 * (1 + path.length_m) + 1e-6
        assert abs((flown[-1, 2] - end[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-9
        assert path.length_m >= math.hypot(end[0] - start[0], end[1] - start[1]) - 1e-9
        assert path.length_m == pytest.approx(float(dubins_length(*start, *end, R)))
    assert {"LSL", "RSR", "LSR", "RSL"} <= words and words & {"RLR", "LRL"}


def test_no_other_path_of_the_six_words_is_shorter_than_the_one_chosen():
    """Against a brute force over each word's geometry: sampled arcs of the first and last circle joined by a
    straight (CSC) never beat the closed form by more than the sampling error."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        start = (0.0, 0.0, 0.0)
        end = (*rng.uniform(-120, 120, 2), rng.uniform(-math.pi, math.pi))
        best = float(dubins_length(*start, *end, R))
        brute = math.inf
        for s0 in (1.0, -1.0):  # left or right first circle
            c0 = np.array([0.0, s0 * R])
            for s1 in (1.0, -1.0):
                c1 = np.array([end[0] - s1 * R * math.sin(end[2]), end[1] + s1 * R * math.cos(end[2])])
                for t in np.linspace(0.0, 2 * math.pi, 721):  # leave the first circle after turning t
                    h = s0 * t
                    p = c0 + s0 * R * np.array([math.sin(h), -math.cos(h)])
                    # the tangent point on the last circle where heading h meets it, if the line reaches it
                    q = c1 + s1 * R * np.array([math.sin(h), -math.cos(h)])
                    v = q - p
                    along = v @ np.array([math.cos(h), math.sin(h)])
                    if along < 0 or abs(v @ np.array([-math.sin(h), math.cos(h)])) > 1e-1:
                        continue
                    turn_end = (s1 * (end[2] - h)) % (2 * math.pi)
                    brute = min(brute, R * t + along + R * turn_end)
        assert best <= brute + 1.0


def test_a_tours_headings_are_chosen_by_dynamic_programming():
    """Three points on a line flown straight through (heading east at each): the DP finds the straight
    line's length; a fixed first heading west pays for turning round first."""
    xy = np.array([[0.0, 0.0], [200.0, 0.0], [400.0, 0.0]])
    legs = leg_lengths(xy, R, count=8)
    assert 400.0 == pytest.approx(path_length(legs, [0, 1, 2]), abs=1e-6)
    west = path_length(legs, [0, 1, 2], first_heading=4)
    assert west > 400.0 + math.pi * R
    assert path_length(legs, [0, 2, 1]) > 400.0 + 2 * R  # a reversal costs a turn


def test_the_dubins_anchor_improves_a_tour_keeping_its_ends():
    """The heading-discretised Dubins tour improver: a permutation with the same first and last point, no
    longer (Dubins) than the tour it was given, and shorter for a polyline tour of points 40-80 m apart."""
    from pathguard.planning import plan_route
    from pathguard.planning.dubins import improve_order

    rng = np.random.default_rng(1)
    xy = np.vstack([np.zeros((1, 2)), rng.uniform(-250, 250, (25, 2))])
    path = [*plan_route(xy, algorithm="sga", seed=1).order, 0]
    legs = leg_lengths(xy, R)
    before = path_length(legs, path)
    better, length = improve_order(xy, path, R, budget_s=5.0)
    assert (0, 0) == (better[0], better[-1]) and sorted(better[:-1]) == list(range(len(xy)))
    assert length == pytest.approx(path_length(legs, better))
    assert length < before
