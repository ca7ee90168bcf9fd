"""What of a replanned route still stands once the aircraft reached some of its TPs (``legs_past``)."""

from __future__ import annotations

from pathguard.decision.active_route import Leg, legs_past

# the replan's route: the NN detour's temporary TP, TP 1, TP 0 round an arc of detour points, TP 2
ROUTE = [Leg("temp", (85.0, 348.0)), Leg("tp", (300.0, 400.0), 1), Leg("tp", (0.0, 415.0), 0),
         Leg("detour", (0.0, 452.0)), Leg("detour", (20.0, 409.0)), Leg("tp", (300.0, 0.0), 2)]
NORTH, WEST = (0.0, 1.0), (-1.0, 0.0)


def test_the_route_on_from_tps_reached_in_its_order_stands():
    assert ROUTE[2:] == legs_past(ROUTE, {1}, (150.0, 407.0), WEST)
    assert ROUTE[3:] == legs_past(ROUTE, {1, 0}, (0.0, 420.0), NORTH)


def test_its_detour_points_behind_the_aircraft_are_left_out():
    assert ROUTE[4:] == legs_past(ROUTE, {1, 0}, (5.0, 455.0), (1.0, 0.0))
    assert ROUTE[5:] == legs_past(ROUTE, {1, 0}, (0.0, 460.0), NORTH)


def test_tps_reached_in_another_order_or_none_left_give_nothing():
    assert legs_past(ROUTE, {0}, (0.0, 420.0), NORTH) is None  # the route would fly back to TP 1 first
    assert legs_past(ROUTE, {0, 1, 2}, (300.0, 0.0), NORTH) is None
    assert legs_past(ROUTE, set(), (0.0, 300.0), NORTH) is None
