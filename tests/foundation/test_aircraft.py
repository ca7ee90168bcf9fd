"""The turning physics the avoidance is sized from: radius, reaction, the distance a turn needs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pathguard.aircraft import (
    G_M_S2,
    avoid_distance_m,
    max_speed_for_range,
    reaction_distance_m,
    turn_radius_m,
    wall_distance_m,
)


def flown_closest_approach(speed: float, bank: float, ahead_m: float, radius_m: float) -> float:
    """Fly it: straight on for the reaction distance, then a full-bank turn; the closest the path
    comes to an obstacle centre ``ahead_m`` + ``radius_m`` ahead, less its radius."""
    d = reaction_distance_m(speed, bank)
    r_turn = turn_radius_m(speed, bank)
    straight = np.column_stack([np.zeros(200), np.linspace(0.0, d, 200)])
    angle = np.linspace(0.0, math.pi, 4000)
    arc = np.column_stack([r_turn * (1 - np.cos(angle)), d + r_turn * np.sin(angle)])
    path = np.vstack([straight, arc])
    centre = np.array([0.0, ahead_m + radius_m])
    return float(np.min(np.hypot(*(path - centre).T))) - radius_m


def test_turn_radius_is_v_squared_over_g_tan_bank():
    """At 22 m/s and 45 degrees of bank the radius is 22^2 / g, about 49 m; at 65 degrees about 23 m."""
    assert 22.0 ** 2 / G_M_S2 == pytest.approx(turn_radius_m(22.0, 45.0))
    assert 23.0 == pytest.approx(turn_radius_m(22.0, 65.0), abs=0.1)


def test_avoid_distance_with_a_point_obstacle_is_reaction_plus_the_chord():
    """For a point obstacle the turn must start sqrt(c^2 + 2 c R) short of it, after the reaction distance."""
    v, bank, c = 15.0, 45.0, 10.0
    r_turn = turn_radius_m(v, bank)
    expected = reaction_distance_m(v, bank) + math.sqrt(c * c + 2 * c * r_turn)
    assert expected == pytest.approx(avoid_distance_m(v, bank, c, obstacle_radius_m=0.0))


@pytest.mark.parametrize(("speed", "bank", "clearance", "radius"), [(10.0, 45.0, 15.0, 10.0), (22.0, 65.0, 10.0, 8.0),
                                                                    (22.0, 45.0, 10.0, 10.0), (14.0, 30.0, 5.0, 3.0)])
def test_a_turn_begun_at_the_avoid_distance_passes_by_the_clearance_when_flown(speed, bank, clearance, radius):
    """Flying the straight-then-turn path from the avoid distance passes the obstacle by the clearance,
    and from 5 m closer by less."""
    ahead = avoid_distance_m(speed, bank, clearance, obstacle_radius_m=radius)
    assert clearance == pytest.approx(flown_closest_approach(speed, bank, ahead, radius), abs=0.05)
    assert flown_closest_approach(speed, bank, ahead - 5.0, radius) < clearance - 0.5


@pytest.mark.parametrize(("speed", "bank", "clearance"), [(10.0, 45.0, 15.0), (22.0, 65.0, 10.0), (14.0, 30.0, 5.0)])
def test_a_wall_met_square_on_needs_the_reaction_a_turn_radius_and_the_clearance(speed, bank, clearance):
    """Flown: a face square across the track, seen at the wall distance, is passed by the clearance (the
    quarter turn leaves the aircraft flying along it), and from 5 m closer by 5 m less; the tower formula
    tends to it as the obstacle grows."""
    ahead = wall_distance_m(speed, bank, clearance)
    d, r_turn = reaction_distance_m(speed, bank), turn_radius_m(speed, bank)
    angle = np.linspace(0.0, math.pi / 2, 4000)
    furthest = d + r_turn * np.sin(angle).max()  # how far toward the face the straight-then-turn path reaches
    assert clearance == pytest.approx(ahead - furthest, abs=1e-6)
    assert ahead == pytest.approx(d + r_turn + clearance)
    assert avoid_distance_m(speed, bank, clearance, obstacle_radius_m=1e5) == pytest.approx(ahead, abs=0.05)
    assert avoid_distance_m(speed, bank, clearance, obstacle_radius_m=10.0) < ahead


def test_max_speed_for_a_sensor_range_is_the_inverse():
    """The speed a 40 m sensor allows needs 40 m, and the distance grows with speed."""
    v = max_speed_for_range(40.0, 45.0, 10.0)
    assert 40.0 == pytest.approx(avoid_distance_m(v, 45.0, 10.0), abs=0.01)
    assert avoid_distance_m(v + 1.0, 45.0, 10.0) > 40.0
    assert 0.0 == max_speed_for_range(1.0, 45.0, 10.0)


def test_the_l1_guidance_widens_the_turn_of_a_fast_aircraft():
    """AP_L1_Control asks at most 4 zeta^2 v^2 / L1 (L1 = zeta T v / pi): at 22 m/s with SITL's NAVL1_PERIOD 15
    that is a 35 m circle, wider than the 65-degree bank limit's 23 m; a slow aircraft's bank limit rules."""
    from pathguard.aircraft import Aircraft, l1_turn_radius_m

    l1 = 0.75 * 15.0 * 22.0 / math.pi
    assert 22.0 ** 2 / (4 * 0.75 ** 2 * 22.0 ** 2 / l1) == pytest.approx(l1_turn_radius_m(22.0, 15.0, 0.75))
    sitl = Aircraft(bank_limit_deg=65.0, airspeed_cruise_m_s=22.0, navl1_period_s=15.0)
    assert 35.0 == pytest.approx(sitl.turn_radius_m(22.0), abs=0.1)
    slow = Aircraft(bank_limit_deg=20.0, navl1_period_s=5.0)
    assert turn_radius_m(10.0, 20.0) == slow.turn_radius_m(10.0)
    # the wider turn needs more room ahead, so a sensor allows less speed than the bank limit alone says
    assert sitl.avoid_distance_m(22.0, 15.0) > avoid_distance_m(22.0, 65.0, 15.0) + 5.0
    assert sitl.max_speed_for_range(38.0, 15.0) < max_speed_for_range(38.0, 65.0, 15.0)
    assert 38.0 == pytest.approx(sitl.avoid_distance_m(sitl.max_speed_for_range(38.0, 15.0), 15.0), abs=0.01)


def test_the_simulated_guidance_flies_the_l1_circle():
    """The built-in simulator's L1 steering, a carrot always 90 degrees off, asks for the circle T v / (4 pi zeta);
    its plane, turning at TURN_EFFICIENCY of the coordinated rate (as SITL's does), flies it 1/k as wide."""
    from pathguard.aircraft import TURN_EFFICIENCY, l1_turn_radius_m
    from pathguard.flight_model import (
        AircraftState,
        Demand,
        Limits,
        bank_to_carrot,
        l1_distance_m,
        step,
    )

    st = AircraftState(u_m=100.0, airspeed_m_s=22.0, on_ground=False, vn_m_s=22.0)
    limits = Limits(math.radians(65.0), 3.0, 4.0, 10.0, 30.0)
    l1 = l1_distance_m(22.0, 15.0, 0.75)
    pts = []
    for k in range(3000):
        # the carrot square to the right of the velocity: eta = 90 degrees, the largest demand
        carrot = (st.e_m + st.vn_m_s, st.n_m - st.ve_m_s)
        step(st, Demand(bank_to_carrot(st, carrot, l1, 0.75), 0.0, 22.0), limits, (0.0, 0.0), 0.02)
        if k > 1000:
            pts.append((st.e_m, st.n_m))
    p = np.array(pts)
    radius = float(np.mean(np.hypot(*(p - p.mean(axis=0)).T)))
    assert l1_turn_radius_m(22.0, 15.0, 0.75) / TURN_EFFICIENCY == pytest.approx(radius, rel=0.01)


def test_stall_prevention_makes_the_tightest_turn_faster_than_the_minimum_airspeed():
    """SITL's plane (ROLL_LIMIT_DEG 65, AIRSPEED_MIN 10, NAVL1_PERIOD 15): at 10 m/s stall prevention allows
    25 degrees, a wider turn than at 11 m/s (34 degrees); the sensor's speed is the faster one, and no
    slower than the tightest (flown on SITL: a tower met 38 m ahead passed by 9.6 m at 10 m/s, 14.1 at 11)."""
    from pathguard.aircraft import Aircraft, speed_plan, stall_bank_limit_deg

    assert 25.0 == stall_bank_limit_deg(10.0, 10.0, 65.0) == stall_bank_limit_deg(8.0, 10.0, 65.0)
    assert math.degrees(math.acos(1 / 1.1**2)) == pytest.approx(stall_bank_limit_deg(11.0, 10.0, 65.0))
    assert 65.0 == stall_bank_limit_deg(22.0, 10.0, 65.0)
    sitl = Aircraft(65.0, 22.0, 10.0, 30.0, 15.0, 0.75)
    assert sitl.turn_radius_m(10.0) > sitl.turn_radius_m(11.0)
    assert Aircraft(65.0, 22.0, 10.0, 30.0, 15.0, 0.75, stall_prevention=False).turn_radius_m(10.0) < \
        sitl.turn_radius_m(11.0)
    plan = speed_plan(sitl, 38.0, 15.0)
    assert plan.target_m_s is not None and 10.5 < plan.tightest_m_s <= plan.target_m_s < 12.0
    assert sitl.avoid_distance_m(plan.target_m_s, 15.0) <= 38.0 < sitl.avoid_distance_m(10.0 + 0.5, 15.0)


@pytest.mark.parametrize(("airspeed", "asked", "flown"), [(11.1, 17.7, 27.2), (14.0, 22.1, 35.3), (16.0, 25.4, 40.1),
                                                          (18.0, 28.6, 45.1)])
def test_the_circle_settled_on_is_the_one_arduplanes_loiter_flies(airspeed, asked, flown):
    """SITL's plane (ROLL_LIMIT_DEG 65, AIRSPEED_MIN 10, NAVL1_PERIOD 15) flown straight and level at each airspeed,
    then sent a DO_REPOSITION to the centre of the circle asked, tangent to its course (the reflex's hard turn), at
    1.06 times the airspeed through the air: it settles on 27.2-45.1 m, 1.5 times the circle asked, banking less than
    it may (35 of 35 degrees at 11.1 m/s, 40 of 59 at 14), and a wall met square on is passed 34-35 m on from the
    command at 11.1 m/s, not the 27 m the circle asked gives. ``circle_m`` is within 1 m of each."""
    from pathguard.aircraft import Aircraft
    from pathguard.flight_model import SITL_WARMER_K, eas2tas

    sitl = Aircraft(65.0, 22.0, 10.0, 30.0, 15.0, 0.75)
    tas = eas2tas(634.0, SITL_WARMER_K)
    assert asked == pytest.approx(sitl.turn_radius_m(airspeed), abs=0.3)
    assert flown == pytest.approx(sitl.circle_m(airspeed, tas), abs=1.0)
    # a quarter turn from the reading: the reaction, then the circle settled on (SITL: 35.2 m from the command at
    # 1x, 2.4 m more for the 0.2 s from the reading)
    if airspeed == 11.1:
        assert 35.2 + 2.4 == pytest.approx(sitl.wall_distance_m(airspeed, 0.0, tas), abs=1.5)
