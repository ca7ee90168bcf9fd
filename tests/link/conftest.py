"""Link test rigs: real MAVSDK over loopback UDP against the built-in SimAutopilot, or real
ArduPlane SITL (started by ``pathguard.testing.ArduPlaneSitl``) for tests marked ``sitl``."""

from __future__ import annotations

from collections.abc import AsyncIterator

import pytest
from link_peers import Rig, autopilot_cfg, free_udp_port, start_sim, stop_sim

from pathguard.configuration import MissionConfig
from pathguard.link import Vehicle
from pathguard.testing import ArduPlaneSitl

SITL_SPEEDUP = 5.0


@pytest.fixture
async def sim_rig() -> AsyncIterator[Rig]:
    port = free_udp_port()
    sim = await start_sim(port)
    vehicle = Vehicle(autopilot_cfg(f"udpin://127.0.0.1:{port}"), MissionConfig())
    try:
        await vehicle.connect()
        yield Rig(vehicle, sim)
    finally:
        await vehicle.close()
        await stop_sim(sim)


@pytest.fixture(params=["sim", pytest.param("sitl", marks=pytest.mark.sitl)])
async def rig(request: pytest.FixtureRequest) -> AsyncIterator[Rig]:
    if request.param == "sitl":
        binary = request.getfixturevalue("sitl_binary")
        async with ArduPlaneSitl(binary=binary, speedup=SITL_SPEEDUP) as sitl:
            vehicle = Vehicle(autopilot_cfg(sitl.url, connect_timeout_s=30.0, ready_timeout_s=60.0), MissionConfig())
            try:
                await vehicle.connect()
                yield Rig(vehicle, None)
            finally:
                await vehicle.close()
        return
    port = free_udp_port()
    sim = await start_sim(port)
    vehicle = Vehicle(autopilot_cfg(f"udpin://127.0.0.1:{port}"), MissionConfig())
    try:
        await vehicle.connect()
        yield Rig(vehicle, sim)
    finally:
        await vehicle.close()
        await stop_sim(sim)
