"""Real ArduPlane SITL (ArduPilot's own firmware): the fixture, and the link's contract with it.

Skipped, with the reason, only where no SITL binary exists (``PATHGUARD_SITL_BIN`` or
``../shared/sitl/arduplane``).
"""

from __future__ import annotations

import asyncio
import os

import numpy as np
import pytest

from pathguard.configuration import AutopilotConfig, MissionConfig
from pathguard.link import Vehicle
from pathguard.link.missions import build_mission_items
from pathguard.link.state import PlaneMode
from pathguard.sim.scenario import load_scenario
from pathguard.sim.sitl import ArduPlaneSitl

pytestmark = pytest.mark.sitl

SPEEDUP = 10.0


def process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


async def test_fixture_starts_sitl_with_home_heading_and_parameters_and_ends_it_by_pid(sitl_binary):
    """SITL boots on its own instance and ports at the given Home and heading, with the given
    parameters, and is gone after stop."""
    home = (47.397742, 8.545594, 488.0)
    sitl = ArduPlaneSitl(binary=sitl_binary, home=home, heading_deg=300.0, speedup=SPEEDUP,
                         params={"AIRSPEED_CRUISE": 14.0, "ROLL_LIMIT_DEG": 40.0})
    async with sitl:
        pid, workdir = sitl.pid, sitl.workdir
        assert process_alive(pid)
        assert (workdir / "eeprom.bin").exists()
        truth = sitl.truth()
        assert abs(home[0] - truth.lat_deg) < 1e-4 and abs(home[1] - truth.lon_deg) < 1e-4
        assert (14.0, 40.0) == (await asyncio.to_thread(sitl.get_param, "AIRSPEED_CRUISE"),
                                await asyncio.to_thread(sitl.get_param, "ROLL_LIMIT_DEG"))
        assert SPEEDUP == await asyncio.to_thread(sitl.get_param, "SIM_SPEEDUP")
        # The aircraft sits pointing where it was told (the EKF's yaw settles within a few degrees).
        for _ in range(100):
            yaw = sitl.truth().yaw_deg
            if abs((yaw - 300.0 + 180.0) % 360.0 - 180.0) < 5.0:
                break
            await asyncio.sleep(0.1)
        assert abs((sitl.truth().yaw_deg - 300.0 + 180.0) % 360.0 - 180.0) < 5.0
    assert not process_alive(pid)
    assert not workdir.exists()


async def test_two_sitl_instances_run_side_by_side_on_their_own_ports(sitl_binary):
    """Two fixtures at once pick different instances and ports, and each answers on its own."""
    async with ArduPlaneSitl(binary=sitl_binary, speedup=SPEEDUP) as a, ArduPlaneSitl(
            binary=sitl_binary, speedup=SPEEDUP, home=(47.397742, 8.545594, 488.0)) as b:
        assert a.instance != b.instance and a.port != b.port
        assert a.truth().lat_deg < 0 < b.truth().lat_deg


async def test_mission_round_trip_arming_guided_and_back_to_auto_on_arduplane(sitl_binary):
    """On ArduPlane, a mission uploads and reads back field by field, the aircraft arms and flies it in
    AUTO, a reposition takes it to GUIDED, and resume_auto returns it to AUTO at the item asked for."""
    scenario = load_scenario("no_obstacle")
    async with ArduPlaneSitl.for_scenario(scenario, binary=sitl_binary, speedup=SPEEDUP) as sitl:
        vehicle = Vehicle(AutopilotConfig(url=sitl.url), MissionConfig(), url=sitl.url)
        await vehicle.connect()
        try:
            assert vehicle.identity.is_arduplane
            state = await vehicle.wait_ready(60.0)
            assert state.home is not None
            route = np.array(scenario.tp_enu())[:, :2]
            items = build_mission_items(route, MissionConfig(), vehicle.frame)
            result = await vehicle.upload_mission(items)
            assert (True, "verified") == (result.verified, result.outcome)
            assert [] == await vehicle.verify_mission()
            await vehicle.start_mission()
            assert vehicle.state.armed and PlaneMode.AUTO == vehicle.state.custom_mode
            await vehicle.wait_for(lambda s: s.alt_rel_m > 20.0, 60.0, "climbing out")
            here = vehicle.state
            await vehicle.reposition(here.lat_deg, here.lon_deg, 60.0)
            assert PlaneMode.GUIDED == vehicle.state.custom_mode
            await vehicle.resume_auto(3)
            assert PlaneMode.AUTO == vehicle.state.custom_mode
            await vehicle.wait_for(lambda s: s.mission_current == 3, 10.0, "MISSION_CURRENT 3")
        finally:
            await vehicle.close()


async def test_a_scenarios_aircraft_is_set_on_arduplane_read_back_and_a_wrong_heading_is_named(sitl_binary):
    """On SITL with its own plane.parm, the scenario's [vehicle] and [wind] become ArduPlane parameters
    (read back), and an aircraft standing 60 degrees off the scenario's takeoff heading is reported."""
    from dataclasses import replace

    from pathguard.sim.autopilot_setup import apply_scenario

    base = load_scenario("no_obstacle")  # takes off along 0 degrees
    scenario = replace(base, wind=replace(base.wind, speed_m_s=4.0, from_deg=270.0))
    async with ArduPlaneSitl(binary=sitl_binary, heading_deg=300.0, speedup=SPEEDUP) as sitl:
        vehicle = Vehicle(AutopilotConfig(url=sitl.url), MissionConfig(), url=sitl.url)
        await vehicle.connect()
        try:
            await vehicle.wait_ready(60.0)
            await asyncio.sleep(3.0)  # the EKF's yaw settles
            report = await apply_scenario(vehicle, scenario)
            assert (True, {}) == (report.sitl, report.failed)
            assert {"AIRSPEED_CRUISE": 10.0, "ROLL_LIMIT_DEG": 45.0, "SIM_WIND_SPD": 4.0,
                    "SIM_WIND_DIR": 270.0} == {k: report.set[k] for k in ("AIRSPEED_CRUISE", "ROLL_LIMIT_DEG",
                                                                          "SIM_WIND_SPD", "SIM_WIND_DIR")}
            assert 10.0 == await asyncio.to_thread(sitl.get_param, "AIRSPEED_CRUISE")
            assert not report.heading_ok and abs(report.heading_error_deg - 60.0) < 6.0
            aircraft = await vehicle.read_aircraft()
            assert (45.0, 10.0) == (aircraft.bank_limit_deg, aircraft.airspeed_cruise_m_s)
        finally:
            await vehicle.close()
