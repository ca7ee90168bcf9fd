"""The pointer's schedule: the five directions in turn, and the whole pattern aimed off the nose within its travel."""

from __future__ import annotations

import math

from pathguard.configuration import LidarConfig
from pathguard.drivers.pointing import DEFAULT_ORDER, PointingSchedule


def test_the_schedule_visits_its_order_one_dwell_each() -> None:
    schedule = PointingSchedule(LidarConfig().sectors, 0.002)
    assert list(DEFAULT_ORDER) == [schedule.at(0.001 + 0.002 * k).name for k in range(len(DEFAULT_ORDER))]
    assert 0.0 == schedule.at(0.0).aim_deg


def test_an_aim_turns_every_direction_and_is_held_to_the_pointers_travel() -> None:
    sectors = LidarConfig().sectors
    schedule = PointingSchedule(sectors, 0.002, aim_limit_deg=30.0)
    assert -12.5 == schedule.aim(-12.5)
    for k in range(len(DEFAULT_ORDER)):
        d = schedule.at(0.001 + 0.002 * k)
        assert (d.azimuth_deg, d.elevation_deg, d.aim_deg) == (
            sectors[d.name].azimuth_deg - 12.5, sectors[d.name].elevation_deg, -12.5)
    assert 30.0 == schedule.aim(55.0) and 30.0 == schedule.at(0.001).azimuth_deg
    assert -30.0 == schedule.aim(-90.0)
    assert 0.0 == schedule.aim(math.nan)  # no course known: back on the nose
    fixed = PointingSchedule(sectors, 0.002)  # no travel: a pointer that cannot aim stays on the nose
    assert 0.0 == fixed.aim(20.0) and 0.0 == fixed.at(0.001).azimuth_deg


def test_heads_visits_fan_out_either_side_of_the_nose_and_the_other_directions_stay_put() -> None:
    sectors = LidarConfig().sectors
    schedule = PointingSchedule(sectors, 0.002, fan_deg=12.0, aim_limit_deg=30.0)
    heads = [d.azimuth_deg for d in schedule.directions if d.name == "head"]
    assert [0.0, -12.0, 0.0, 12.0] == heads
    assert all(d.azimuth_deg == sectors[d.name].azimuth_deg for d in schedule.directions if d.name != "head")
    schedule.aim(5.0)  # the aim turns the fan with the rest
    assert [5.0, -7.0, 5.0, 17.0] == [schedule.at(0.001 + 0.002 * k).azimuth_deg for k in (0, 2, 4, 6)]


def test_a_fan_outside_heads_window_is_a_config_error() -> None:
    from dataclasses import replace

    cfg = LidarConfig()
    assert cfg.validate() is None
    key, why = replace(cfg, head_fan_deg=15.0).validate()
    assert "head_fan_deg" == key and "half_width_deg = 15" in why
