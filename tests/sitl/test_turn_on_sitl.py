"""The reflex's hard turn as ArduPlane flies it: the circle its loiter settles on and the room a quarter turn takes.

SITL's own plane.parm is flown straight and level at the airspeed pathguard slows it to for a 40 m LIDAR, then
sent the reflex's DO_REPOSITION (the centre of the circle asked, tangent to the course). What it flies is what
``Aircraft.circle_m`` and ``Aircraft.wall_distance_m`` say a turn needs: the speed plan's word on walls.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from pathguard.configuration import AutopilotConfig, MissionConfig
from pathguard.decision.speed_governor import USABLE_RANGE
from pathguard.flight_model import SITL_WARMER_K, eas2tas
from pathguard.link import Vehicle
from pathguard.link.missions import build_mission_items
from pathguard.sim.scenario import load_scenario
from pathguard.sim.sitl import ArduPlaneSitl

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(300)]

SPEEDUP = 10.0
AIRSPEED_M_S = 11.1  # what the speed plan flies SITL's plane at for a 40 m LIDAR
SETTLE_S = 35.0  # straight and level at that airspeed before the turn
TURN_S = 30.0  # flown round the circle: two turns, the second settled


async def _sim_wait(sitl: ArduPlaneSitl, seconds: float) -> None:
    t0 = sitl.sim_time_s()
    while sitl.sim_time_s() - t0 < seconds:
        await asyncio.sleep(0.02)


async def test_the_hard_turn_settles_on_the_circle_the_speed_plan_sizes_walls_with(sitl_binary):
    """Asked for 17.7 m at 11.1 m/s, SITL's plane settles on ~27 m (its loiter's PD term against an airframe that
    turns at 0.74 of the coordinated rate), and its course is 90 degrees round ~35 m on from the command: what a
    wall met square on takes, where a quarter turn of the circle asked says 27 m."""
    async with ArduPlaneSitl.for_scenario(load_scenario("layouts/wall"), binary=sitl_binary, speedup=SPEEDUP,
                                          vehicle=False) as sitl:
        v = Vehicle(AutopilotConfig(url=sitl.url), MissionConfig(), url=sitl.url)
        await v.connect()
        try:
            await v.wait_ready(120.0)
            aircraft = await v.read_aircraft()
            far = np.array([[0.0, -800.0], [0.0, -6000.0], [0.0, 6000.0]])  # a long straight leg south
            assert (await v.upload_mission(build_mission_items(far, MissionConfig(), v.frame))).verified
            await v.start_mission()
            await v.wait_for(lambda s: s.alt_rel_m > 45.0, 60.0, "the climb to cruise")
            await v.resume_auto(3)
            await v.change_speed(AIRSPEED_M_S)
            await _sim_wait(sitl, SETTLE_S)
            s = v.state
            course = math.radians(s.course_deg)
            ahead = np.array([math.sin(course), math.cos(course)])
            right = np.array([ahead[1], -ahead[0]])
            asked = aircraft.turn_radius_m(s.airspeed_m_s)
            start = np.array([s.e_m, s.n_m])
            lat, lon, _ = v.frame.to_geodetic(start + right * asked)
            t0 = sitl.sim_time_s()
            await v.reposition(float(lat), float(lon), float(s.alt_rel_m), loiter_radius_m=asked, ccw=False)
            await v.change_speed(AIRSPEED_M_S)  # a mode change restores cruise
            samples = []
            while sitl.sim_time_s() - t0 < TURN_S:
                st = v.state
                samples.append((sitl.sim_time_s() - t0, st.e_m, st.n_m, st.course_deg))
                await asyncio.sleep(0.02)
        finally:
            await v.close()
    a = np.array(samples)
    turned = np.degrees(np.unwrap(np.radians(a[:, 3] - s.course_deg)))
    assert (turned >= 90.0).any(), turned[-5:]
    along90 = float((a[np.argmax(turned >= 90.0), 1:3] - start) @ ahead)
    late = a[a[:, 0] > TURN_S / 2.5]
    fit = np.linalg.lstsq(np.c_[2 * late[:, 1], 2 * late[:, 2], np.ones(len(late))],
                          late[:, 1] ** 2 + late[:, 2] ** 2, rcond=None)[0]
    settled = math.sqrt(fit[2] + fit[0] ** 2 + fit[1] ** 2)
    tas = eas2tas(v.frame.alt_m + MissionConfig().cruise_alt_m, SITL_WARMER_K)
    circle = aircraft.circle_m(AIRSPEED_M_S, tas)
    # measured (1x and 10x): 27.1-27.4 m against 17.7 asked; the course round 90 degrees 33.8-35.2 m on
    assert settled > 1.3 * asked, (settled, asked)
    assert circle == pytest.approx(settled, abs=2.0), (circle, settled)
    # the wall distance counts from the reading: the daemon's reaction (REACTION_S) before the command
    wall = aircraft.wall_distance_m(AIRSPEED_M_S, 0.0, tas)
    assert wall - 5.0 <= along90 <= wall + 1.0, (along90, wall)
    # and so the 38 m a 40 m LIDAR gives passes a face by a few metres, not by a 10 m margin
    assert 40.0 * USABLE_RANGE - along90 < 10.0, along90
