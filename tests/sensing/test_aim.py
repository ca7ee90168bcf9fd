"""The pointer aimed along the ground track: the crab read from telemetry's course and heading."""

from __future__ import annotations

import math

from pathguard.configuration import LidarConfig
from pathguard.drivers.pointing import PointingSchedule
from pathguard.link.state import VehicleState
from pathguard.sensing.aim import TrackAim, crab_deg


def state(course: float, heading: float, speed: float = 10.0) -> VehicleState:
    return VehicleState(course_deg=course, heading_deg=heading, groundspeed_m_s=speed)


def test_the_crab_is_the_course_less_the_heading_either_side_of_north() -> None:
    # 5 m/s from the west on a 10 m/s wing tracking north: the nose 30 degrees left of the track,
    # which lies 30 degrees right of the nose.
    heading = 360.0 - math.degrees(math.asin(5.0 / 10.0))
    assert abs(crab_deg(state(0.0, heading)) - 30.0) < 1e-9
    assert abs(crab_deg(state(350.0, 10.0)) + 20.0) < 1e-9
    assert 0.0 == crab_deg(state(90.0, 60.0, speed=1.0))  # too slow for the course to mean anything
    assert 0.0 == crab_deg(VehicleState())  # nothing known yet


def test_track_aim_turns_the_pattern_onto_the_track_within_the_pointers_travel() -> None:
    schedule = PointingSchedule(LidarConfig().sectors, 0.002, aim_limit_deg=30.0)
    aim = TrackAim(schedule)
    assert 20.0 == aim.on_state(state(100.0, 80.0)) and 20.0 == schedule.at(0.001).azimuth_deg
    assert -30.0 == aim.on_state(state(40.0, 80.0))  # 40 degrees left: held to the travel
    assert 0.0 == aim.on_state(state(80.0, 80.0))
