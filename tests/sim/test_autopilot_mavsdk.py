"""The real MAVSDK 4 client flies the simulated autopilot over loopback UDP."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import math
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission_raw import MissionItem
from sim_testkit import free_udp_port

from pathguard.geodesy import LocalFrame
from pathguard.sim.autopilot import DEFAULT_HOME, SimAutopilot
from pathguard.sim.vehicle import Mode

FRAME = LocalFrame(*DEFAULT_HOME)
REL = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
LEGS_EN = [(0.0, 300.0), (300.0, 300.0), (40.0, 20.0)]


def e7(deg: float) -> int:
    return round(deg * 1e7)


def planned_items() -> list[MissionItem]:
    lat0, lon0 = DEFAULT_HOME[0], DEFAULT_HOME[1]
    items = [MissionItem(0, REL, 16, 1, 1, 0, 0, 0, 0, e7(lat0), e7(lon0), 0.0, 0),
             MissionItem(1, REL, 22, 0, 1, 0, 0, 0, 0, 0, 0, 30.0, 0)]
    for i, (e, n) in enumerate(LEGS_EN, start=2):
        lat, lon, _ = FRAME.to_geodetic((e, n, 0.0))
        items.append(MissionItem(i, REL, 16, 0, 1, 0, 15.0, 0, 0, e7(float(lat)), e7(float(lon)), 40.0, 0))
    return items


def fields(item: MissionItem) -> tuple:
    return (item.seq, item.frame, item.command, item.autocontinue, item.param1, item.param2, item.param3,
            item.param4, item.x, item.y, item.z)


def cross_track_m(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    ab = (b[0] - a[0], b[1] - a[1])
    length = math.hypot(*ab)
    t = max(0.0, min(1.0, ((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / length**2))
    return math.hypot(p[0] - a[0] - t * ab[0], p[1] - a[1] - t * ab[1])


@contextlib.asynccontextmanager
async def connected(speedup: float):
    port = free_udp_port()
    async with SimAutopilot(f"udpout:127.0.0.1:{port}", speedup=speedup, warmup_s=0.5) as sim:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(10.0)
            assert system is not None
            yield sim, system
        finally:
            sdk.destroy()


async def collect(agen, sink: list, convert=lambda x: x) -> None:
    async for item in agen:
        sink.append(convert(item))


async def test_mission_upload_download_and_auto_flight():
    """MAVSDK uploads and reads back the mission, arms, starts AUTO and sees every item reached in order on the legs."""
    async with connected(speedup=40.0) as (sim, system):
        mission = MissionRawAsync(system)
        items = planned_items()
        await mission.upload_mission(items)
        back = await mission.download_mission()
        assert [fields(i) for i in items[1:]] == [fields(i) for i in back[1:]]
        assert (16, e7(DEFAULT_HOME[0]), e7(DEFAULT_HOME[1])) == (back[0].command, back[0].x, back[0].y)

        telemetry = TelemetryAsync(system)
        await telemetry.set_rate_position(10.0)
        direct = MavlinkDirectAsync(system)
        reached: list[int] = []
        positions: list[tuple[float, float]] = []
        tasks = [asyncio.create_task(collect(direct.subscribe_message("MISSION_ITEM_REACHED"), reached,
                                             lambda m: json.loads(m.fields_json)["seq"])),
                 asyncio.create_task(collect(telemetry.subscribe_position(), positions,
                                             lambda p: (p.latitude_deg, p.longitude_deg)))]
        assert await sim.async_wait_until(lambda t: t.ready, 5.0)
        await ActionAsync(system).arm()
        wall0, sim0 = time.monotonic(), sim.sim_time_s
        await mission.start_mission()
        try:
            assert await sim.async_wait_until(lambda t: t.mode == Mode.RTL, 30.0)
            await asyncio.sleep(0.3)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
        speedup = (sim.sim_time_s - sim0) / (time.monotonic() - wall0)

    assert [1, 2, 3, 4] == reached
    en = [tuple(FRAME.en(lat, lon)) for lat, lon in positions if lat != 0.0]
    path = [(0.0, 0.0), *LEGS_EN]
    worst = max(min(cross_track_m(p, a, b) for a, b in itertools.pairwise(path)) for p in en)
    # The corner at (0, 300) comes 180 m after the full-throttle takeoff, at ~28 m/s: at 45 degrees and
    # SITL's turn efficiency (aircraft.TURN_EFFICIENCY) a turn of ~110 m, after which the leg on is
    # closed at AP_L1_Control's 45 degrees (75-77 m off at the widest); a wrong-way turn or a loop is > 200 m.
    assert worst < 100.0, f"left the planned legs by {worst:.1f} m"
    assert 100 < len(en)  # streams are capped at 50 Hz of wall time
    assert 25.0 < speedup < 45.0


async def test_guided_reposition_flies_to_the_point():
    """MAVSDK's goto_location (DO_REPOSITION, change-mode flag) puts the plane in GUIDED circling the point."""
    async with connected(speedup=40.0) as (sim, system):
        mission = MissionRawAsync(system)
        await mission.upload_mission(planned_items()[:3])
        assert await sim.async_wait_until(lambda t: t.ready, 5.0)
        await ActionAsync(system).arm()
        await mission.start_mission()
        assert await sim.async_wait_until(lambda t: t.alt_rel_m > 28.0, 20.0)
        target_en = (-250.0, 150.0)
        lat, lon, _ = FRAME.to_geodetic((*target_en, 0.0))
        # MAVSDK's goto_location sends DO_REPOSITION as COMMAND_INT, frame GLOBAL (AMSL), CHANGE_MODE flag.
        await ActionAsync(system).goto_location(float(lat), float(lon), DEFAULT_HOME[2] + 60.0, 0.0)
        assert await sim.async_wait_until(lambda t: t.mode == Mode.GUIDED, 3.0)
        radius = sim.params["WP_LOITER_RAD"]
        assert await sim.async_wait_until(
            lambda t: abs(math.hypot(t.e_m - target_en[0], t.n_m - target_en[1]) - radius) < 8.0
            and abs(t.alt_rel_m - 60.0) < 3.0, 20.0)


@pytest.mark.parametrize("speedup", [1.0, 20.0])
async def test_speedup_scales_simulated_time(speedup):
    """Simulated time (and time_boot_ms) runs ``speedup`` times faster than wall time."""
    sim = SimAutopilot(f"udpout:127.0.0.1:{free_udp_port()}", speedup=speedup)
    async with sim:
        await asyncio.sleep(0.2)
        w0, s0 = time.monotonic(), sim.sim_time_s
        await asyncio.sleep(1.0)
        ratio = (sim.sim_time_s - s0) / (time.monotonic() - w0)
    assert 0.85 * speedup < ratio < 1.1 * speedup
