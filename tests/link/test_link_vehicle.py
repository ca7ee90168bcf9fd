"""The Vehicle facade against the simulated ArduPlane (real MAVSDK, loopback UDP)."""

from __future__ import annotations

import asyncio
import time

import pytest
from link_peers import GcsPeer, Rig, WrongAutopilot, autopilot_cfg, free_udp_port, start_sim, stop_sim
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.configuration import MissionConfig
from pathguard.link import NotArduPlaneError, PlaneMode, SurfaceCommand, Vehicle, build_mission_items
from pathguard.link.errors import MissionError
from pathguard.sim.autopilot import SimAutopilot


def route(vehicle: Vehicle, n: int) -> list:
    cfg = MissionConfig(takeoff=True)
    return build_mission_items([(30.0 * (i % 20), 30.0 * (i // 20) + 100.0) for i in range(n)], cfg,
                               vehicle.frame)


async def test_connect_identifies_arduplane(sim_rig: Rig) -> None:
    """The simulated autopilot is identified as a fixed-wing ArduPilot with its firmware version."""
    ident = sim_rig.vehicle.identity
    assert ("ardupilot", "fixed_wing", "4.5.7", 1) == (ident.autopilot, ident.vehicle, ident.firmware,
                                                       ident.system_id)


async def test_connect_refuses_a_copter() -> None:
    """An ArduPilot quadrotor is refused when autopilot.require_arduplane is set."""
    port = free_udp_port()
    with WrongAutopilot(port):
        vehicle = Vehicle(autopilot_cfg(f"udpin://127.0.0.1:{port}"))
        with pytest.raises(NotArduPlaneError, match="quadrotor"):
            await vehicle.connect()


async def test_connect_times_out_without_autopilot() -> None:
    """No HEARTBEAT within connect_timeout_s is a LinkError naming the URL."""
    port = free_udp_port()
    vehicle = Vehicle(autopilot_cfg(f"udpin://127.0.0.1:{port}", connect_timeout_s=0.5))
    with pytest.raises(Exception, match=f"127.0.0.1:{port}"):
        await vehicle.connect()


async def test_state_is_ready_and_updates_at_10_hz(sim_rig: Rig) -> None:
    """After warm-up the snapshot has position, home and ENU; snapshots come at >= 10 Hz."""
    v = sim_rig.vehicle
    state = await v.wait_ready(10.0)
    assert state.home is not None
    assert abs(state.e_m) < 1.0 and abs(state.n_m) < 1.0
    assert PlaneMode.MANUAL == state.custom_mode
    t0, n = time.monotonic(), 0
    async for _ in v.states():
        n += 1
        if time.monotonic() - t0 >= 1.0:
            break
    assert n >= 10
    assert v.state.link_age_s < 1.5


@pytest.mark.parametrize("waypoints", [1, 20, 300])
async def test_upload_and_verify(rig: Rig, waypoints: int) -> None:
    """A mission of 1, 20 or 300 waypoints is uploaded, read back and verified field by field."""
    v = rig.vehicle
    await v.wait_ready()
    items = route(v, waypoints)
    result = await v.upload_mission(items)
    assert (True, "verified", waypoints + 3) == (result.verified, result.outcome, result.items)
    assert len(items) == len(v.last_verified_mission)
    if rig.sim is not None:
        stored = rig.sim.mission_items()
        assert [(it.x, it.y) for it in items[1:]] == [(it.x, it.y) for it in stored[1:]]


async def test_the_read_back_after_an_upload_asks_for_the_items_at_once(rig: Rig) -> None:
    """ArduPlane answers one mission-protocol message a loop to an upload (and to MAVSDK's download), but
    every MISSION_REQUEST_INT by itself: the verifying read-back of 40 waypoints, asked 16 at a time,
    takes a fraction of the upload's time, and still finds every field."""
    v = rig.vehicle
    await v.wait_ready()
    result = await v.upload_mission(route(v, 40))
    assert (True, "verified") == (result.verified, result.outcome)
    assert result.verify_ms < result.upload_ms / 3, (result.upload_ms, result.verify_ms)
    assert not await v.verify_mission()  # MAVSDK's own download agrees


async def test_newer_upload_supersedes_one_in_flight(sim_rig: Rig) -> None:
    """An upload still in flight is cancelled by a newer one, which is the one verified and kept."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    old, new = route(v, 200), route(v, 5)
    sim.reject_mission_item(100, None)  # the first upload stalls at item 100
    first = asyncio.create_task(v.upload_mission(old))
    assert await sim.async_wait_until(lambda _t: sim.received["MISSION_ITEM_INT"] >= 100, 5.0)
    second = await v.upload_mission(new)
    first_result = await first
    assert ("superseded", False) == (first_result.outcome, first_result.verified)
    assert ("verified", True) == (second.outcome, second.verified)
    assert len(new) == len(sim.mission_items())
    assert len(new) == len(v.last_verified_mission)


async def test_rejected_item_is_reported_and_old_mission_restored(sim_rig: Rig) -> None:
    """A MISSION_ACK error names the item; the last verified mission is put back on the vehicle."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    good = route(v, 4)
    assert (await v.upload_mission(good)).verified
    sim.reject_mission_item(5, mavlink.MAV_MISSION_INVALID_PARAM2)
    result = await v.upload_mission(route(v, 10))
    assert ("rejected", 5, "MAV_MISSION_INVALID_PARAM2") == (result.outcome, result.rejected_seq,
                                                            result.rejected_reason)
    assert result.restored_last_verified
    assert len(good) == len(sim.mission_items())
    assert v.mission_on_vehicle_verified


async def test_silent_autopilot_is_retried(sim_rig: Rig) -> None:
    """An upload the autopilot stops answering times out and succeeds on the retry."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    sim.reject_mission_item(3, None)
    result = await v.upload_mission(route(v, 6))
    assert ("verified", 2) == (result.outcome, result.attempts)


async def test_mission_changed_on_the_vehicle_is_detected(sim_rig: Rig) -> None:
    """A mission altered by someone else (a GCS) no longer verifies, naming the changed item."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    items = route(v, 4)
    assert (await v.upload_mission(items)).verified
    altered = [(it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z) for it in items]
    f, c, p1, p2, p3, p4, x, y, z = altered[3]
    altered[3] = (f, c, p1, p2, p3, p4, x + 50, y, z)
    with GcsPeer(sim.local_address) as gcs:
        ack = await asyncio.get_running_loop().run_in_executor(None, gcs.upload, altered)
    assert mavlink.MAV_MISSION_ACCEPTED == ack
    diffs = await v.verify_mission()
    assert [(3, "x")] == [(d.seq, d.field) for d in diffs]
    assert not v.mission_on_vehicle_verified
    with pytest.raises(MissionError, match="not verified"):
        await v.start_mission()


async def test_auto_refused_without_verified_mission(sim_rig: Rig) -> None:
    """start_mission and resume_auto refuse to enter AUTO before a mission is verified."""
    with pytest.raises(MissionError):
        await sim_rig.vehicle.start_mission()
    with pytest.raises(MissionError):
        await sim_rig.vehicle.resume_auto(2)
    assert PlaneMode.MANUAL == sim_rig.sim.truth.mode


async def test_reposition_then_back_to_auto_at_item_k(rig: Rig) -> None:
    """Flying AUTO, a GUIDED reposition is confirmed by HEARTBEAT, then AUTO resumes at item 3."""
    v = rig.vehicle
    await v.wait_ready()
    assert (await v.upload_mission(route(v, 5))).verified
    await v.start_mission()
    assert (PlaneMode.AUTO, True) == (v.state.custom_mode, v.state.armed)
    lat, lon, _ = v.frame.to_geodetic([300.0, 300.0])
    await v.reposition(lat, lon, 80.0, loiter_radius_m=60.0)
    assert PlaneMode.GUIDED == v.state.custom_mode
    await v.change_altitude(90.0)
    await v.resume_auto(3)
    state = await v.wait_for(lambda s: s.mission_current == 3, 3.0, "mission item 3")
    assert (PlaneMode.AUTO, 3) == (state.custom_mode, state.mission_current)
    if rig.sim is not None:
        # The heartbeat is sent as the command lands; the truth is published at the next physics step.
        assert await rig.sim.async_wait_until(lambda t: (t.mode, t.mission_current) == (PlaneMode.AUTO, 3), 1.0), \
            (rig.sim.truth.mode, rig.sim.truth.mission_current)


async def test_mode_change_made_elsewhere_shows_in_state(sim_rig: Rig) -> None:
    """A pilot's mode switch (not over MAVLink) appears in the snapshot from HEARTBEAT custom_mode."""
    sim_rig.sim.set_mode(PlaneMode.FBWA)
    state = await sim_rig.vehicle.wait_for(lambda s: s.custom_mode == PlaneMode.FBWA, 3.0, "FBWA")
    assert "FBWA" == state.mode


async def test_statustext_and_distance_sensor_reach_the_autopilot(sim_rig: Rig) -> None:
    """STATUSTEXT (chunked past 50 chars) and DISTANCE_SENSOR arrive with the companion's ids."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.statustext("pathguard: obstacle 18 m ahead, turning right", mavlink.MAV_SEVERITY_WARNING)
    await v.statustext("x" * 60)
    v.send_distance_sensor(0, 18.25)
    v.send_distance_sensor(25, None, max_m=40.0)
    ok = await sim.async_wait_until(lambda _t: len(sim.statustexts) >= 3 and 25 in sim.received.distance_sensor,
                                    3.0)
    assert ok
    texts = [(s.sysid, s.compid, s.severity, s.text) for s in sim.statustexts if s.sysid == 1 and s.compid == 195]
    assert (1, 195, mavlink.MAV_SEVERITY_WARNING, "pathguard: obstacle 18 m ahead, turning right") == texts[0]
    assert "x" * 60 == texts[1][3] + texts[2][3]
    assert (1825, 0) == (sim.received.distance_sensor[0].current_distance,
                         sim.received.distance_sensor[0].orientation)
    assert 4001 == sim.received.distance_sensor[25].current_distance
    with pytest.raises(ValueError, match="orientation"):
        v.send_distance_sensor(8, 1.0)


async def test_failed_upload_in_auto_without_fallback_loiters(sim_rig: Rig) -> None:
    """In AUTO with no verified mission to restore, a failed upload switches the vehicle to LOITER."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    theirs = [(it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z)
              for it in route(v, 3)]
    with GcsPeer(sim.local_address) as gcs:  # a mission pathguard never verified
        ack = await asyncio.get_running_loop().run_in_executor(None, gcs.upload, theirs)
    assert mavlink.MAV_MISSION_ACCEPTED == ack
    await v.arm()
    sim.set_mode(PlaneMode.AUTO)  # the pilot's switch: AUTO on whatever the vehicle holds
    await v.wait_for(lambda s: s.custom_mode == PlaneMode.AUTO, 3.0, "AUTO")
    sim.reject_mission_item(2, mavlink.MAV_MISSION_ERROR)
    result = await v.upload_mission(route(v, 3))
    assert ("rejected", False) == (result.outcome, result.restored_last_verified)
    state = await v.wait_for(lambda s: s.custom_mode == PlaneMode.LOITER, 3.0, "LOITER")
    # The simulator's truth is refreshed once a step; its heartbeat can tell the new mode before that.
    deadline = time.monotonic() + 1.0
    while sim.truth.mode != PlaneMode.LOITER and time.monotonic() < deadline:
        await asyncio.sleep(0.01)
    assert PlaneMode.LOITER == sim.truth.mode == state.custom_mode


async def test_flown_mission_reports_items_reached() -> None:
    """Flying AUTO, MISSION_CURRENT and MISSION_ITEM_REACHED show up as the snapshot's progress."""
    port = free_udp_port()
    sim = await start_sim(port, speedup=12.0)
    v = Vehicle(autopilot_cfg(f"udpin://127.0.0.1:{port}"), MissionConfig(takeoff_alt_m=20.0))
    try:
        await v.connect()
        await v.wait_ready()
        items = build_mission_items([(0.0, 150.0), (150.0, 150.0)], v.mission_cfg, v.frame)
        assert (await v.upload_mission(items)).verified
        await v.start_mission()
        state = await v.wait_for(lambda s: (s.last_item_reached or 0) >= 2, 20.0, "item 2 reached")
        assert state.mission_current >= 2
        assert state.alt_rel_m > 10.0
        assert state.groundspeed_m_s > 5.0 and state.airspeed_m_s > 5.0
    finally:
        await v.close()
        await stop_sim(sim)


async def test_tcp_link_uploads_and_verifies() -> None:
    """Over tcpout (SITL's own serial port form) the link connects, uploads and verifies."""
    sim = SimAutopilot("tcpin:127.0.0.1:0", warmup_s=0.5, speedup=4.0).start()
    host, port = sim.local_address
    v = Vehicle(autopilot_cfg(f"tcpout://{host}:{port}"), MissionConfig())
    try:
        await v.connect()
        await v.wait_ready()
        result = await v.upload_mission(route(v, 10))
        assert (True, 13) == (result.verified, len(sim.mission_items()))
    finally:
        await v.close()
        await stop_sim(sim)


async def test_every_outgoing_message_carries_the_documented_ids(sim_rig: Rig) -> None:
    """Out on the wire: all from 1/195 (HEARTBEAT as ONBOARD_CONTROLLER), except RC overrides from 255."""
    v = sim_rig.vehicle
    out: list[bytes] = []
    v.add_byte_tap(lambda data, incoming: None if incoming else out.append(data))
    await v.wait_ready()
    await v.statustext("pathguard: ids")
    v.send_distance_sensor(0, 10.0)
    async with v.surface_override(SurfaceCommand(rudder_deg=10.0), 0.2):
        await asyncio.sleep(0.2)
    lat, lon, _ = v.frame.to_geodetic([100.0, 100.0])
    await v.reposition(lat, lon, 50.0)
    await asyncio.sleep(1.1)  # at least one MAVSDK heartbeat
    parser = mavlink.MAVLink(None)
    by_source: dict[tuple[int, int], set[str]] = {}
    heartbeats = []
    for chunk in out:
        for msg in parser.parse_buffer(chunk) or []:
            by_source.setdefault((msg.get_srcSystem(), msg.get_srcComponent()), set()).add(msg.get_type())
            if msg.get_type() == "HEARTBEAT":
                heartbeats.append((msg.get_srcSystem(), msg.get_srcComponent(), msg.type))
    assert {(1, 195), (255, 195)} == set(by_source)
    assert {"RC_CHANNELS_OVERRIDE"} == by_source[(255, 195)]
    assert {"HEARTBEAT", "STATUSTEXT", "DISTANCE_SENSOR", "COMMAND_INT"} <= by_source[(1, 195)]
    assert {(1, 195, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)} == set(heartbeats)


async def test_sent_monotonic_stamps_when_a_command_and_an_override_left(sim_rig: Rig) -> None:
    """The reflex latency ends when the command's bytes reached the transport: the stamp lies inside
    the call, before its ack came back, and each message id has its own."""
    v = sim_rig.vehicle
    await v.wait_ready()
    out: list[tuple[float, bytes]] = []
    v.add_byte_tap(lambda data, incoming: None if incoming else out.append((time.monotonic(), data)))
    assert v.sent_monotonic("COMMAND_INT") is None
    lat, lon, _ = v.frame.to_geodetic([100.0, 100.0])
    t0 = time.monotonic()
    await v.reposition(lat, lon, 50.0)
    t1 = time.monotonic()
    stamp = v.sent_monotonic("COMMAND_INT")
    parser = mavlink.MAVLink(None)
    tapped = [t for t, chunk in out for m in parser.parse_buffer(chunk) or [] if m.get_type() == "COMMAND_INT"]
    assert stamp is not None and t0 <= stamp <= t1
    assert len(tapped) >= 1 and abs(tapped[-1] - stamp) < 0.005
    async with v.surface_override(SurfaceCommand(rudder_deg=10.0), 0.2):
        first = v.sent_monotonic("RC_CHANNELS_OVERRIDE")  # the first frame goes out on entry
        assert first is not None and first >= t1
        await asyncio.sleep(0.15)
        assert v.sent_monotonic("RC_CHANNELS_OVERRIDE") > first
    assert stamp == v.sent_monotonic("COMMAND_INT")


async def test_arming_is_retried_while_prearm_checks_refuse_and_the_reason_is_named():
    """ArduPlane can refuse to arm for a while after Home is valid: arm() asks again until it
    arms within prearm_wait_s, and without the wait the error carries the PreArm reason."""
    from pathguard.link.errors import CommandError
    from pathguard.link.vehicle import ARM_RETRY_S

    port = free_udp_port()
    sim = await start_sim(port, prearm_s=2.5, speedup=1.0)
    v = Vehicle(autopilot_cfg(f"udpin://127.0.0.1:{port}"), MissionConfig())
    try:
        await v.connect()
        await v.wait_ready()
        with pytest.raises(CommandError, match="MAV_RESULT_FAILED: PreArm: Accels inconsistent"):
            await v.arm(prearm_wait_s=0.0)
        t0 = time.monotonic()
        await v.arm(prearm_wait_s=10.0)
        assert v.state.armed
        assert time.monotonic() - t0 >= ARM_RETRY_S - 0.1  # refused at least once more, then armed
    finally:
        await v.close()
        await stop_sim(sim)
