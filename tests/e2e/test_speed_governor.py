"""Never outrun the sensor: an aircraft whose cruise the LIDAR cannot protect is flown slower."""

from __future__ import annotations

import asyncio
from dataclasses import replace

from pathguard.aircraft import Aircraft
from pathguard.sim.scenario import load_scenario
from pathguard.testing import SimHarness

SPEEDUP = 25.0


async def test_a_fast_aircraft_is_slowed_to_what_the_sensor_allows_and_restored_at_the_end(tmp_path):
    """At 18 m/s cruise a 40 m LIDAR cannot give a 45-degree turn room, so the flight is limited to the
    speed whose turn fits (sent again after each mode change), flown at it, and cruise is restored."""
    base = load_scenario("figure6")
    scenario = replace(base, vehicle=replace(base.vehicle, cruise_m_s=18.0, airspeed_max_m_s=22.0,
                                             airspeed_min_m_s=9.0))
    async with SimHarness(scenario, speedup=SPEEDUP, out_dir=tmp_path) as h:
        first = await h.wait_for("speed_limit", timeout=60)
        await asyncio.sleep(25.0 / SPEEDUP)  # TECS settles on the new airspeed
        assert abs(first["airspeed_m_s"] - h.sim.truth.airspeed_m_s) < 0.5
        assert await h.finished(timeout=150)
        summary = h.write_report()
        plan = h.of_kind("speed_plan")[0]
        aircraft = Aircraft(bank_limit_deg=45.0, airspeed_cruise_m_s=18.0,
                            navl1_period_s=scenario.vehicle.navl1_period_s)
        expected = aircraft.max_speed_for_range(0.95 * 40.0, 15.0)
        assert int(expected * 10) / 10 == plan["target_m_s"]
        assert aircraft.avoid_distance_m(18.0, 15.0) > 40.0
        modes = [e["mode"] for e in h.of_kind("speed_limit")]
        assert "AUTO" == modes[0] and "GUIDED" in modes  # again after the reflex's mode change
        await h.wait_for("speed_restored", timeout=10)
    assert (True, 0) == (summary["completed"], summary["collisions"])
    assert summary["min_clearance_m"] >= 5.0  # seen: 8.0 m (the L1 turn to the temporary TP is not a full-bank one)
