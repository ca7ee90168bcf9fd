"""DISTANCE_SENSOR as ArduPilot reads it: a 45-degree down beam is sent as orientation 25 with the
distance below the aircraft (ArduPlane takes orientation 25 as height), not its slant range."""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace

from pathguard.service.daemon import along_orientation
from pathguard.sim.scenario import ObstacleSpec, load_scenario
from pathguard.testing import SimHarness

CRUISE_M = 22.0  # low enough that the down beam (45 deg, 40 m) reaches the ground: 31 m slant


def test_a_slanted_beam_is_sent_as_its_component_along_the_orientation() -> None:
    """45 deg down: 40 m slant is 28.3 m below; 20 deg up is sent horizontally, 40 m -> 37.6 m."""
    assert math.isclose(along_orientation(40.0, -45.0), 28.284, abs_tol=1e-3)
    assert math.isclose(along_orientation(40.0, 90.0), 40.0)
    assert math.isclose(along_orientation(40.0, 20.0), 37.588, abs_tol=1e-3)
    assert along_orientation(40.0, 0.0) == 40.0


async def test_the_down_sector_reports_height_above_the_ground_in_level_flight() -> None:
    """In level cruise at 22 m over flat ground, orientation 25 carries ~22 m (the ground below,
    which the 45-degree beam sees 31 m away), within 2 m."""
    sc = load_scenario("no_obstacle")
    ground = ObstacleSpec("box", e_m=150.0, n_m=200.0, size_e_m=3000.0, size_n_m=3000.0, base_m=-20.0, top_m=-0.5,
                          name="ground")
    sc = replace(sc, mission=replace(sc.mission, cruise_alt_m=CRUISE_M, takeoff_alt_m=CRUISE_M), obstacle=(ground,))
    pairs: list[tuple[float, float]] = []
    async with SimHarness(sc, speedup=10.0) as h:
        await h.wait_for("mission_started", timeout=60)
        deadline = asyncio.get_running_loop().time() + 40.0
        while len(pairs) < 20 and asyncio.get_running_loop().time() < deadline:
            await asyncio.sleep(0.05)
            t, down = h.sim.truth, h.sim.received.distance_sensor.get(25)
            level = abs(t.roll_deg) < 2.0 and abs(t.pitch_deg) < 2.0 and abs(t.alt_rel_m - CRUISE_M) < 1.5
            if down is not None and level and down.current_distance < down.max_distance:
                pairs.append((down.current_distance / 100.0, t.alt_rel_m + 0.5))
    assert len(pairs) >= 20, pairs
    assert all(abs(d - alt) < 2.0 for d, alt in pairs), pairs
