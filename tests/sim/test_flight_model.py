"""The kinematic fixed-wing model: coordinated turns, limits, guidance, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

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
    """A steady coordinated turn has radius v²/(g·tan(bank))."""
    st = airborne(speed)
    demand = Demand(math.radians(bank_deg), 0.0, speed)
    for _ in range(500):
        flight.step(st, demand, LIMITS, (0.0, 0.0), 0.02)
    pts = []
    for _ in range(3000):
        flight.step(st, demand, LIMITS, (0.0, 0.0), 0.02)
        pts.append((st.e_m, st.n_m))
    expected = speed**2 / (flight.G_M_S2 * math.tan(math.radians(bank_deg)))
    assert round(expected, 2) == round(circle_radius(np.array(pts)), 2)


def test_bank_is_limited():
    """A bank demand beyond the limit gives the limit's radius."""
    st = airborne()
    for _ in range(3000):
        flight.step(st, Demand(math.radians(80.0), 0.0, 10.0), LIMITS, (0.0, 0.0), 0.02)
    assert 45.0 == round(math.degrees(st.roll_rad), 6)


def test_climb_and_sink_limits():
    """Climb and sink rates never exceed TECS_CLMB_MAX / TECS_SINK_MAX."""
    st = airborne()
    rates = []
    for demand in (50.0, -50.0):
        for _ in range(500):
            flight.step(st, Demand(0.0, demand, 10.0), LIMITS, (0.0, 0.0), 0.02)
            rates.append(st.climb_m_s)
    assert (3.0, -4.0) == (round(max(rates), 3), round(min(rates), 3))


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
    true_speed = 10.0 * flight.eas2tas(v.frame.alt_m + 100.0)  # ArduPlane holds equivalent airspeed
    expected = true_speed**2 / (flight.G_M_S2 * math.tan(math.radians(45.0)))
    assert round(expected, 1) == round(circle_radius(np.array(pts)), 1)


def test_equivalent_airspeed_is_flown_faster_up_high():
    """ISA: at sea level true and equivalent airspeed agree; at SITL's ~640 m the air is ~6 % thinner."""
    assert 1.0 == flight.eas2tas(0.0)
    assert 1.032 == pytest.approx(flight.eas2tas(644.0), abs=0.001)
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
    for _ in range(6000):
        carrot = flight.track_carrot((st.e_m, st.n_m), (0.0, 0.0), (0.0, 10000.0), 40.0)
        flight.step(st, Demand(flight.bank_to_carrot(st, carrot, 40.0), 0.0, 10.0), LIMITS, (0.0, 0.0), 0.02)
    assert 0.0 == round(st.e_m)
