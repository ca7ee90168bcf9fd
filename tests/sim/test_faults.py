"""The companion's faults as `pathguard run` injects them: counted on the autopilot's clock."""

from __future__ import annotations

import time

import pytest

from pathguard.sim.autopilot_clock import AutopilotClock


def test_the_autopilot_clock_is_measured_against_wall_time() -> None:
    wall = time.monotonic()
    heard = [(wall - 2.0, 100.0)]
    clock = AutopilotClock(lambda: heard[-1])
    clock.now_s()
    assert 1.0 == clock.rate()  # one sample: nothing to measure yet
    for sample in [(wall - 1.0, 110.0), (wall, 120.0)]:  # an autopilot at 10x
        heard.append(sample)
        now = clock.now_s()
    assert 10.0 == pytest.approx(clock.rate())
    assert 120.0 <= now < 121.0  # the last sample carried on at the measured rate


def test_an_autopilot_restart_begins_the_measurement_again() -> None:
    wall = time.monotonic()
    heard: list = [None]
    clock = AutopilotClock(lambda: heard[-1])
    assert clock.now_s() is None
    for sample in [(wall - 2.0, 300.0), (wall - 1.0, 305.0), (wall - 0.5, 1.0), (wall, 1.5)]:
        heard.append(sample)
        clock.now_s()
    assert 1.0 == pytest.approx(clock.rate())  # 0.5 s over 0.5 s since the restart, not 5x from before it
