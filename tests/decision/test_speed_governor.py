"""The speed governor's limit in wind: the sensor's range bounds the speed over the ground toward what
lies ahead, so a tailwind along the track lowers the airspeed flown; into wind the plan holds."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from pathguard.aircraft import Aircraft
from pathguard.configuration import Config
from pathguard.decision.speed_governor import USABLE_RANGE, SpeedGovernor
from pathguard.link.state import VehicleState

CLEARANCE_M = 15.0


def governor(aircraft: Aircraft, speedup: float = 1.0) -> SpeedGovernor:
    return SpeedGovernor(SimpleNamespace(aircraft=aircraft), Config(), events=None, speedup=speedup)


def test_a_tailwind_lowers_the_airspeed_so_the_groundspeed_keeps_within_the_sensor():
    """10 m/s cruise with 45 degrees of bank: the 38 m the sensor gives is just enough in still air. With
    2 m/s behind, 12 m/s over the ground would need more: the limit is the airspeed whose groundspeed fits,
    and a turn at that groundspeed is given room by the range. The minimum airspeed bounds it below."""
    aircraft = Aircraft(bank_limit_deg=45.0, airspeed_cruise_m_s=10.0, airspeed_min_m_s=7.0, navl1_period_s=15.0)
    g = governor(aircraft)
    range_m = 40.0 * USABLE_RANGE
    assert g.plan.target_m_s is None and g.limit_for(0.0) is None
    assert g.limit_for(-3.0) is None  # into wind: cruise
    assert aircraft.avoid_distance_m(10.0 + 2.0, CLEARANCE_M) > range_m
    limit = g.limit_for(2.0)
    assert limit is not None and 7.0 < limit < 10.0
    assert aircraft.avoid_distance_m(limit + 2.0, CLEARANCE_M) <= range_m
    assert aircraft.avoid_distance_m(limit + 0.5 + 2.0, CLEARANCE_M) > range_m  # and no slower than a step needs
    assert 7.0 == g.limit_for(5.0)


def test_a_fast_aircraft_keeps_its_plan_into_wind_and_goes_lower_with_wind_behind():
    aircraft = Aircraft(bank_limit_deg=45.0, airspeed_cruise_m_s=18.0, airspeed_min_m_s=9.0, navl1_period_s=15.0)
    g = governor(aircraft)
    assert g.plan.target_m_s is not None and g.plan.target_m_s < 18.0
    assert g.plan.target_m_s == g.limit_for(0.0) == g.limit_for(-4.0)
    assert g.limit_for(3.0) < g.plan.target_m_s


def test_the_tailwind_is_groundspeed_less_airspeed_averaged_over_flight_seconds():
    """At speedup 10, telemetry 0.01 wall seconds apart is 0.1 flight seconds: after 20 flight seconds of 14 m/s
    over the ground at 10 m/s the estimate is 4 m/s; one gust sample barely moves it."""
    g = governor(Aircraft(airspeed_min_m_s=7.0), speedup=10.0)
    for k in range(200):
        g.observe(VehicleState(t_monotonic=k * 0.01, groundspeed_m_s=14.0, airspeed_m_s=10.0))
    assert g.tailwind_m_s == pytest.approx(4.0, abs=0.05)
    g.observe(VehicleState(t_monotonic=2.0, groundspeed_m_s=20.0, airspeed_m_s=10.0))
    assert g.tailwind_m_s < 4.2
    g.observe(VehicleState(t_monotonic=2.1, groundspeed_m_s=0.0, airspeed_m_s=0.0))  # on the ground: ignored
    assert g.tailwind_m_s > 4.0


def test_what_the_unknown_temperature_makes_of_still_air_at_speed_is_not_taken_for_a_tailwind():
    """18 m/s through air 15 K warmer than ISA reads 0.7 m/s more over the ground than the equivalent airspeed
    scaled by ISA says: still air, so the plan's limit stands; 2 m/s behind is a tailwind and lowers it."""
    g = governor(Aircraft(bank_limit_deg=45.0, airspeed_cruise_m_s=18.0, airspeed_min_m_s=9.0, navl1_period_s=15.0))
    for k in range(100):
        g.observe(VehicleState(t_monotonic=float(k), groundspeed_m_s=18.7, airspeed_m_s=18.0, alt_amsl_m=0.0))
    assert g.tailwind_m_s == pytest.approx(0.7, abs=0.01)
    assert g.limit_for(g.tailwind_m_s) == g.plan.target_m_s
    assert g.limit_for(2.0) < g.plan.target_m_s


def test_a_tailwind_never_slows_the_aircraft_below_the_speed_of_its_shortest_turn():
    """SITL's plane (65 degrees, AIRSPEED_MIN 10, NAVL1_PERIOD 15): flown at 11.1 m/s, stall prevention leaves
    it 34 degrees of bank, at 10 m/s only 25. Slower in a tailwind its turn would need more room, not less:
    the limit holds at the shortest turn's speed, never AIRSPEED_MIN."""
    aircraft = Aircraft(65.0, 22.0, 10.0, 30.0, 15.0, 0.75)
    g = governor(aircraft)
    assert 11.0 <= g.plan.tightest_m_s <= g.plan.target_m_s == g.limit_for(0.0)
    assert g.limit_for(3.0) >= g.plan.tightest_m_s > aircraft.airspeed_min_m_s  # not 10 m/s (checked: without
    # the floor the 3 m/s behind takes it there)


def test_a_turn_onto_a_downwind_leg_lowers_the_limit_as_the_course_comes_round():
    """4 m/s of wind toward the east, flown north crabbed into it (10 m/s through the air, 9.2 over the ground):
    no tailwind, cruise. Turned onto an eastbound leg, the first snapshot (banked, so it tells no wind of its
    own) has the 4 m/s behind it and the limit goes down at once; groundspeed less airspeed averaged along the
    track, as the tailwind was taken before, still said a headwind after it (bench avoid seed 14 met a low building
    at 12.5 m/s over the ground seconds after such a turn, with cruise still asked)."""
    import math

    g = governor(Aircraft(bank_limit_deg=45.0, airspeed_cruise_m_s=10.0, airspeed_min_m_s=7.0, navl1_period_s=15.0),
                 speedup=10.0)
    crab = -math.degrees(math.asin(0.4))
    for k in range(300):  # 30 flight seconds
        g.observe(VehicleState(t_monotonic=k * 0.01, groundspeed_m_s=math.sqrt(84.0), airspeed_m_s=10.0,
                               course_deg=0.0, heading_deg=crab % 360.0, roll_deg=0.0, alt_amsl_m=0.0))
    assert g.wind_en == pytest.approx((4.0, 0.0), abs=0.01)
    assert g.tailwind_m_s == pytest.approx(0.0, abs=0.01) and g.limit_for(g.tailwind_m_s) is None
    g.observe(VehicleState(t_monotonic=3.01, groundspeed_m_s=14.0, airspeed_m_s=10.0, course_deg=90.0,
                           heading_deg=80.0, roll_deg=30.0, alt_amsl_m=0.0))
    assert g.tailwind_m_s == pytest.approx(4.0, abs=0.01)
    assert g.limit_for(g.tailwind_m_s) is not None and g.limit_for(g.tailwind_m_s) <= 7.5
    assert g._along_m_s < 0.2  # what the track's average alone would have said


def test_cruise_comes_back_whenever_no_tailwind_is_told():
    """A limit only one step under cruise (a turn's course sweeping past downwind, 9.5 of 10 m/s) is not raised by
    the two-step rule that keeps gusts from toggling it; into wind, or in still air, the plan's speed comes back."""
    g = governor(Aircraft(bank_limit_deg=45.0, airspeed_cruise_m_s=10.0, airspeed_min_m_s=7.0, navl1_period_s=15.0))
    g.limit_m_s = 9.5
    g.tailwind_m_s = 0.3  # under still air's 0.5 m/s
    assert g.limit_for(g.tailwind_m_s) is None and g._changes(None)
    g.limit_m_s, g.tailwind_m_s = 9.0, 0.6  # a tailwind told: one step up waits for the next (the step rule)
    assert 9.5 == g.limit_for(g.tailwind_m_s) and not g._changes(9.5)
