"""Link loss and the GCS failsafe: detected, reported, recovered without restarting."""

from __future__ import annotations

import asyncio

from link_peers import GcsPeer, Rig, autopilot_cfg, free_udp_port, start_sim, stop_sim
from structlog.testing import capture_logs

from pathguard.configuration import MissionConfig
from pathguard.link import PlaneMode, SurfaceCommand, Vehicle, build_mission_items


def events(logs: list[dict]) -> list[str]:
    return [e["event"] for e in logs]


async def test_link_dropped_for_5_s_is_reported_and_recovered(sim_rig: Rig) -> None:
    """Five silent seconds are a link loss; afterwards streams flow and the mission re-verifies."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    assert (await v.upload_mission(build_mission_items([(0.0, 200.0), (200.0, 0.0)], MissionConfig(),
                                                       v.frame))).verified
    with capture_logs() as logs:
        sim.set_link_silent(5.0)
        lost = await v.wait_for(lambda s: not s.link_ok, 3.0, "link loss")
        assert lost.link_age_s > v.cfg.heartbeat_timeout_s
        back = await v.wait_for(lambda s: s.link_ok, 8.0, "link restored")
        assert back.link_age_s < v.cfg.heartbeat_timeout_s
        await v.wait_for(lambda _s: "mission_reverified" in events(logs), 5.0, "mission re-verified")
    names = events(logs)
    assert ["link_lost", "link_restored"] == [n for n in names if n.startswith("link_")]
    assert v.mission_on_vehicle_verified
    assert v.state.position_age_s < 0.5


async def test_reboot_loses_streams_and_mission_the_link_reports(sim_rig: Rig) -> None:
    """After an autopilot reboot the streams are asked for again and the lost mission is found and
    reported (``recoveries``), not mended: what goes on board is the mission owner's to decide."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    items = build_mission_items([(0.0, 300.0), (300.0, 300.0), (300.0, 0.0)], MissionConfig(), v.frame)
    assert (await v.upload_mission(items)).verified
    with capture_logs() as logs:
        sim.reboot(down_s=2.5)
        await v.wait_for(lambda s: not s.link_ok, 4.0, "link loss")
        await v.wait_for(lambda s: s.link_ok, 6.0, "link restored")
        await v.wait_for(lambda s: s.position_age_s < 0.3, 5.0, "position stream")
        # The silence may be told as a link loss before (or instead of) the boot: either check finds it.
        await v.wait_for(lambda _s: any(r["outcome"] == "changed" for r in v.recoveries), 8.0, "mission re-verified")
    assert "mission_changed_while_away" in events(logs)
    assert "changed" in {r["outcome"] for r in v.recoveries}
    assert {r["cause"] for r in v.recoveries} <= {"reboot", "link"}
    assert not v.mission_on_vehicle_verified
    assert len(sim.mission_items()) < len(items)  # nothing uploaded behind the owner's back


async def test_gcs_loss_still_triggers_failsafe_while_pathguard_runs(sim_rig: Rig) -> None:
    """pathguard's heartbeats and traffic (companion ids) do not hide a lost GCS from the autopilot."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    sim.set_param("FS_GCS_ENABL", 1)
    sim.set_param("FS_LONG_TIMEOUT", 2.0)
    sim.set_param("FS_LONG_ACTN", 1)
    await v.wait_ready()
    with GcsPeer(sim.local_address) as gcs:
        await asyncio.sleep(1.2)  # the autopilot has seen its GCS
        assert (await v.upload_mission(build_mission_items([(0.0, 400.0), (400.0, 400.0)], MissionConfig(),
                                                           v.frame))).verified
        await v.start_mission()
        async with v.surface_override(SurfaceCommand(aileron_deg=5.0), 0.3):
            await asyncio.sleep(0.3)
        gcs.beating = False
        for _ in range(30):  # pathguard keeps talking the whole time
            await v.statustext("pathguard: sweep clear")
            v.send_distance_sensor(0, 35.0)
            if sim.truth.mode == PlaneMode.RTL:
                break
            await asyncio.sleep(0.2)
    assert PlaneMode.RTL == sim.truth.mode
    assert v.link_ok
    state = await v.wait_for(lambda s: s.custom_mode == PlaneMode.RTL, 2.0, "RTL in HEARTBEAT")
    assert "RTL" == state.mode
    assert any("Failsafe" in text for _, text in v.statustexts)


async def test_companion_using_the_gcs_id_would_hide_gcs_loss() -> None:
    """Control: were the companion's heartbeats sent as the GCS id, the lost GCS would go unnoticed."""
    port = free_udp_port()
    sim = await start_sim(port)
    sim.set_param("FS_GCS_ENABL", 1)
    sim.set_param("FS_LONG_TIMEOUT", 2.0)
    masked = Vehicle(autopilot_cfg(f"udpin://127.0.0.1:{port}", system_id=255), MissionConfig())
    try:
        await masked.connect()
        await masked.wait_ready()
        with GcsPeer(sim.local_address) as gcs:
            await asyncio.sleep(1.2)
            assert (await masked.upload_mission(build_mission_items([(0.0, 400.0)], MissionConfig(),
                                                                    masked.frame))).verified
            await masked.start_mission()
            gcs.beating = False
            await asyncio.sleep(3.5)
        assert PlaneMode.AUTO == sim.truth.mode
    finally:
        await masked.close()
        await stop_sim(sim)


async def test_close_during_a_transfer_to_a_dead_autopilot_returns(sim_rig: Rig) -> None:
    """Shutdown with an upload in flight to a silent autopilot cancels it and returns promptly."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    sim.set_link_silent(True)
    upload = asyncio.create_task(v.upload_mission(build_mission_items(
        [(10.0 * i, 100.0) for i in range(50)], MissionConfig(), v.frame)))
    await asyncio.sleep(0.5)
    t0 = asyncio.get_running_loop().time()
    await asyncio.wait_for(v.close(), 8.0)
    result = await asyncio.wait_for(upload, 3.0)
    assert asyncio.get_running_loop().time() - t0 < 6.0
    assert (False, "closed") == (result.verified, result.outcome)
