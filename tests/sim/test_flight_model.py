"""The kinematic fixed-wing model: coordinated turns, limits, guidance, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pathguard import aircraft
from pathguard import flight_model as flight
from pathguard.flight_model import AircraftState, Demand, Limits, Wind
from pathguard.geodesy import LocalFrame
from pathguard.sim.autopilot import DEFAULT_HOME
from pathguard.sim.params import Params
from pathguard.sim.vehicle import Mode, Vehicle

LIMITS = Limits(math.radians(45.0), 3.0, 4.0, 7.0, 16.0)


def circle_radius(points: np.ndarray) -> float:
    """Least-squares circle fit (Kasa)."""
    x, y = points[:, 0], points[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x**2 + y**2
    cx, cy, c = np.linalg.lstsq(a, b, rcond=None)[0]
    return float(math.sqrt(c + (cx / 2) ** 2 + (cy / 2) ** 2))


def airborne(speed: float = 10.0) -> AircraftState:
    return AircraftState(u_m=100.0, airspeed_m_s=speed, on_ground=False)


@pytest.mark.parametrize(("speed", "bank_deg"), [(10.0, 45.0), (10.0, 30.0), (14.0, 20.0)])
def test_turn_radius_matches_bank(speed, bank_deg):
    """A steady turn at a bank has SITL's radius: v²/(k·g·tan(bank)), k its measured turn efficiency."""
    st = airborne(speed)
    demand = Demand(math.radians(bank_deg), 0.0, speed)
    for _ in range(500):
        flight.step(st, demand, LIMITS, (0.0, 0.0), 0.02)
    pts = []
    for _ in range(3000):
        flight.step(st, demand, LIMITS, (0.0, 0.0), 0.02)
        pts.append((st.e_m, st.n_m))
    expected = speed**2 / (aircraft.TURN_EFFICIENCY * flight.G_M_S2 * math.tan(math.radians(bank_deg)))
    assert round(expected, 2) == round(circle_radius(np.array(pts)), 2)


def test_bank_is_limited():
    """A bank demand beyond the limit gives the limit's radius."""
    st = airborne()
    for _ in range(3000):
        flight.step(st, Demand(math.radians(80.0), 0.0, 10.0), LIMITS, (0.0, 0.0), 0.02)
    assert 45.0 == round(math.degrees(st.roll_rad), 6)


def test_climb_and_sink_limits():
    """Climb and sink rates never exceed TECS_CLMB_MAX / TECS_SINK_MAX, and the climb never what SITL's airframe
    manages at that airspeed (2.2 m/s at 10 m/s, whatever TECS_CLMB_MAX asks)."""
    for speed, climb_max in ((16.0, 3.0), (10.0, 2.2)):
        st = airborne(speed)
        rates = []
        for demand in (50.0, -50.0):
            for _ in range(500):
                flight.step(st, Demand(0.0, demand, speed), LIMITS, (0.0, 0.0), 0.02)
                rates.append(st.climb_m_s)
        assert (climb_max, -4.0) == (round(max(rates), 3), round(min(rates), 3))
    assert flight.airframe_climb(27.0) == pytest.approx(8.0)


def test_fbwa_full_roll_override_turns_at_the_bank_limit():
    """In FBWA a full-right roll override banks at ROLL_LIMIT_DEG and turns with the matching radius."""
    v = Vehicle(LocalFrame(*DEFAULT_HOME), Params(), Wind())
    v.state = airborne()
    v.armed = True
    v.set_mode(Mode.FBWA)
    pts = []
    for k in range(4000):
        v.rc.apply([1900, 65535, 65535, 65535, 65535, 65535, 65535, 65535], now_wall=0.0)
        v.step(0.02, now_wall=0.0)
        if k > 1000:
            pts.append((v.state.e_m, v.state.n_m))
    true_speed = 10.0 * flight.eas2tas(v.frame.alt_m + 100.0, flight.SITL_WARMER_K)  # ArduPlane holds EAS
    expected = true_speed**2 / (aircraft.TURN_EFFICIENCY * flight.G_M_S2 * math.tan(math.radians(45.0)))
    assert round(expected, 1) == round(circle_radius(np.array(pts)), 1)


def test_equivalent_airspeed_is_flown_faster_up_high():
    """ISA: at sea level true and equivalent airspeed agree; at SITL's ~640 m the air is ~6 % thinner."""
    assert 1.0 == flight.eas2tas(0.0)
    assert 1.032 == pytest.approx(flight.eas2tas(644.0), abs=0.001)
    assert 1.062 == pytest.approx(flight.eas2tas(634.0, flight.SITL_WARMER_K), abs=0.001)  # SITL's, measured
    st = airborne(20.0)
    for _ in range(100):
        flight.step(st, Demand(0.0, 0.0, 20.0), Limits(0.7, 3.0, 4.0, 10.0, 30.0), (0.0, 0.0), 0.1, 1.05)
    assert 21.0 == pytest.approx(st.groundspeed_m_s)
    assert 20.0 == pytest.approx(st.airspeed_m_s)


def test_wind_drifts_the_ground_track():
    """Wind adds to the air velocity: a 3 m/s easterly wind moves a north-flying plane east at 3 m/s."""
    st = airborne()
    for _ in range(500):
        flight.step(st, Demand(0.0, 0.0, 10.0), LIMITS, (3.0, 0.0), 0.02)
    assert (3.0, 10.0) == (round(st.ve_m_s, 6), round(st.vn_m_s, 6))


def test_turbulence_is_deterministic_with_a_seed():
    """The same seed gives the same gusts; another seed gives others."""
    def gusts(seed):
        w = Wind(0.0, 0.0, 2.0, seed)
        return [w.step(0.02) for _ in range(200)]
    assert gusts(7) == gusts(7)
    assert gusts(7) != gusts(8)


def test_l1_guidance_converges_onto_the_track():
    """Starting 50 m off a north-going track, L1 guidance brings the plane within 1 m of it."""
    st = airborne()
    st.e_m = 50.0
    nu = 0.0
    for _ in range(6000):
        bank, nu = flight.l1_waypoint_bank(st, (0.0, 0.0), (0.0, 10000.0), 40.0, 0.75, nu)
        flight.step(st, Demand(bank, 0.0, 10.0), LIMITS, (0.0, 0.0), 0.02)
    assert 0.0 == round(st.e_m)


def _flying_auto(waypoints_en: list[tuple[float, float]]) -> Vehicle:
    """A vehicle in the air heading north at (0, 0), its mission the waypoints (Home first, then NAV_WAYPOINTs)."""
    from pathguard.sim.mission import MissionItem

    frame = LocalFrame(*DEFAULT_HOME)
    v = Vehicle(frame, Params(), Wind())
    v.state = airborne()
    v.armed = True
    items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, 0, 0, 0.0, 0)]
    for k, (e, n) in enumerate(waypoints_en, start=1):
        lat, lon, _ = (float(c) for c in frame.to_geodetic(np.array([e, n, 0.0])))
        items.append(MissionItem(k, 3, 16, 0, 1, 0, 15.0, 0, 0, round(lat * 1e7), round(lon * 1e7), 100.0, 0))
    v.replace_mission(items)
    return v


def test_the_first_waypoint_after_a_mode_change_or_set_current_is_flown_from_where_the_aircraft_is():
    """ArduPlane's Plane::set_next_WP: after entering AUTO (or a MISSION_SET_CURRENT, or a takeoff) the
    waypoint is flown straight at from wherever the aircraft is, every step, not along a line; the
    waypoint after it tracks the leg from the one before."""
    v = _flying_auto([(300.0, 0.0), (300.0, 300.0), (0.0, 300.0)])
    v.set_mode(Mode.AUTO)
    assert (1, False) == (v.nav.seq, v.nav.crosstrack)
    for _ in range(400):  # turning east towards item 1: the line it aims along moves with it
        v.step(0.05, now_wall=0.0)
    assert v.nav.seq == 1 and not v.nav.crosstrack
    while v.nav.seq == 1:
        v.step(0.05, now_wall=0.0)
    assert (2, True) == (v.nav.seq, v.nav.crosstrack)
    assert v.nav.prev_en == pytest.approx((300.0, 0.0), abs=0.5)  # the leg from item 1
    v.set_current(3)
    assert (3, False) == (v.nav.seq, v.nav.crosstrack)
    assert v.nav.prev_en == pytest.approx((v.state.e_m, v.state.n_m))


def test_flown_straight_at_a_waypoint_the_track_does_not_come_back_to_the_first_line():
    """Heading north with the waypoint 400 m east: flown at from where it is (ArduPlane), the aircraft
    turns and goes straight for it, so halfway it is still off the line from where it started; held
    to that line (cross-tracking) it would be back on it by then."""
    def offset_halfway(crosstrack: bool) -> float:
        v = _flying_auto([(400.0, 0.0)])
        v.set_mode(Mode.AUTO)
        v.nav.crosstrack = crosstrack
        while v.state.e_m < 200.0:
            v.step(0.05, now_wall=0.0)
        return v.state.n_m

    assert offset_halfway(False) > 4.0 > 1.0 > abs(offset_halfway(True))




def test_the_turn_is_wider_at_the_speed_a_takeoff_ends_at_and_a_bank_slows_the_aircraft():
    """SITL's plane turns at 0.74 of the coordinated rate up to 22 m/s and at 0.5 from 30 m/s; slowing down,
    a 45-degree bank sheds airspeed twice as fast as level flight (the load factor squared)."""
    assert aircraft.turn_efficiency(10.0) == aircraft.turn_efficiency(22.0) == aircraft.TURN_EFFICIENCY
    assert aircraft.turn_efficiency(26.0) == pytest.approx(
        (aircraft.TURN_EFFICIENCY + aircraft.TURN_EFFICIENCY_FAST) / 2)
    assert aircraft.turn_efficiency(34.0) == aircraft.TURN_EFFICIENCY_FAST
    slowed = {}
    for bank in (0.0, 45.0):
        st = airborne(28.0)
        st.roll_rad = math.radians(bank)
        flight.step(st, Demand(math.radians(bank), 0.0, 10.0), LIMITS, (0.0, 0.0), 0.1)
        slowed[bank] = 28.0 - st.airspeed_m_s
    assert slowed[0.0] == pytest.approx(flight.AIRSPEED_DECEL_M_S2 * 0.1)
    assert slowed[45.0] == pytest.approx(slowed[0.0] * 2.0, rel=0.01)


def test_far_off_the_track_l1_closes_it_at_45_degrees():
    """AP_L1_Control holds the capture angle asin(crosstrack / L1) to 45 degrees: 300 m east of a north
    track, the plane heads for it at 45 degrees (not straight across), then settles on it."""
    st = airborne()
    st.e_m, st.vn_m_s = 300.0, 10.0
    nu, courses = 0.0, []
    for k in range(6000):
        bank, nu = flight.l1_waypoint_bank(st, (0.0, 0.0), (0.0, 10000.0), 40.0, 0.75, nu)
        flight.step(st, Demand(bank, 0.0, 10.0), LIMITS, (0.0, 0.0), 0.02)
        if k > 500 and st.e_m > 60.0:
            courses.append(math.degrees(math.atan2(st.ve_m_s, st.vn_m_s)))
    assert courses and -47.0 < float(np.median(courses)) < -43.0
    assert 0.0 == round(st.e_m)


def test_far_behind_the_first_waypoint_l1_flies_back_to_it():
    """Farther than L1 behind a (inside 45 degrees of the line run back), the plane turns for a itself."""
    st = airborne()
    st.e_m, st.n_m, st.vn_m_s = -100.0, -200.0, 10.0
    _, nu = flight.l1_waypoint_bank(st, (0.0, 0.0), (0.0, 1000.0), 40.0)
    assert nu == pytest.approx(math.atan2(100.0, 200.0), abs=1e-6)  # the bearing to a, right of the nose
    st.n_m = -20.0  # within L1 of a: the line itself, closed at the 45-degree limit
    _, nu = flight.l1_waypoint_bank(st, (0.0, 0.0), (0.0, 1000.0), 40.0)
    assert nu == pytest.approx(math.pi / 4, abs=1e-6)


def test_a_leg_whose_finish_line_is_behind_starts_where_the_aircraft_is():
    """Plane::set_next_WP: already past the next waypoint's finish line, the leg is tracked from here."""
    assert flight.leg_start((0.0, 85.0), (0.0, 100.0), (5.0, 90.0)) == (0.0, 85.0)
    assert flight.leg_start((0.0, 85.0), (0.0, 100.0), (5.0, 190.0)) == (0.0, 100.0)


def test_stall_prevention_caps_the_bank_near_the_minimum_airspeed():
    """ArduPlane's Plane::update_load_factor: at AIRSPEED_MIN a 60-degree demand is flown at 25 degrees, at
    1.3 times it at acos(1/1.3^2) = 53.7 degrees, and without stall prevention at the bank limit."""
    def steady_bank(speed: float, stall_prevention: bool) -> float:
        limits = Limits(math.radians(65.0), 3.0, 4.0, 10.0, 30.0, stall_prevention)
        st = airborne(speed)
        for _ in range(1000):
            flight.step(st, Demand(math.radians(60.0), 0.0, speed), limits, (0.0, 0.0), 0.02)
        return math.degrees(st.roll_rad)

    assert 25.0 == pytest.approx(steady_bank(10.0, True), abs=0.01)
    assert math.degrees(math.acos(1 / 1.3**2)) == pytest.approx(steady_bank(13.0, True), abs=0.3)
    assert 60.0 == pytest.approx(steady_bank(10.0, False), abs=0.01)


def test_a_reposition_circles_the_point_at_the_radius_it_asks_for():
    """DO_REPOSITION's param3 over 1 m is the circle GUIDED flies round the point
    (ModeGuided::set_radius_and_direction); 0 leaves WP_LOITER_RAD (Plane::update_loiter). AP_L1_Control's
    loiter asks V^2/r plus a PD term of the radial error; a plane that turns at TURN_EFFICIENCY of the
    coordinated rate settles where the PD makes up the rest: r = (R + sqrt(R^2 + 4 (1 - k) V^2 / (k w^2))) / 2,
    w = 2 pi / NAVL1_PERIOD (a 25 m circle at 10 m/s: ~33 m)."""
    from pathguard.aircraft import turn_efficiency

    def settled(radius: float, v: Vehicle) -> float:
        k, w = turn_efficiency(v.state.airspeed_m_s), 2 * math.pi / v.params["NAVL1_PERIOD"]
        speed = v.state.groundspeed_m_s
        return (radius + math.sqrt(radius**2 + 4 * (1 - k) * speed**2 / (k * w * w))) / 2

    def flown_radius(radius: float) -> tuple[float, float]:
        v = _flying_auto([(400.0, 0.0)])
        v.set_mode(Mode.AUTO)
        lat, lon, _ = (float(c) for c in v.frame.to_geodetic(np.array([200.0, 300.0, 0.0])))
        assert v.reposition(lat, lon, 100.0, ccw=False, change_mode=True, radius_m=radius)
        pts = []
        for k in range(6000):
            v.step(0.05, now_wall=0.0)
            if k >= 4000:
                pts.append((v.state.e_m - 200.0, v.state.n_m - 300.0))
        return float(np.median(np.hypot(*np.array(pts).T))), settled(radius or v.params["WP_LOITER_RAD"], v)

    (tight, tight_law), (wide, wide_law) = flown_radius(25.0), flown_radius(0.0)
    assert 25.0 < tight < Params()["WP_LOITER_RAD"] < wide
    assert tight == pytest.approx(tight_law, abs=1.0) and wide == pytest.approx(wide_law, abs=1.0)
