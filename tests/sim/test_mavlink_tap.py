"""MavlinkTap relays an autopilot's UDP link to a companion unchanged, both ways, and counts what the
companion sends: the built-in autopilot on one side, a pymavlink peer in pathguard's place on the other."""

from __future__ import annotations

import time

from pymavlink import mavutil

from pathguard.service.sim_flight import free_udp_port
from pathguard.sim.autopilot import SimAutopilot
from pathguard.testing import MavlinkTap


def test_the_tap_relays_both_ways_and_counts_the_companions_messages() -> None:
    daemon_port = free_udp_port()
    peer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{daemon_port}", source_system=1, source_component=191)
    with MavlinkTap(daemon_port) as tap:
        sim = SimAutopilot(f"udpout:127.0.0.1:{tap.port}", warmup_s=0.1).start()
        try:
            assert peer.wait_heartbeat(timeout=5.0) is not None  # the autopilot's, through the tap
            for _ in range(3):
                peer.mav.mission_request_list_send(1, 1)
                peer.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                time.sleep(0.05)
            count = peer.recv_match(type="MISSION_COUNT", blocking=True, timeout=3.0)
            deadline = time.monotonic() + 2.0
            while sim.received["MISSION_REQUEST_LIST"] < 3 and time.monotonic() < deadline:
                time.sleep(0.02)
        finally:
            sim.stop()
            peer.close()
    assert count is not None and 1 == count.count  # the answer came back: Home only
    assert 3 == sim.received["MISSION_REQUEST_LIST"] == tap.count("MISSION_REQUEST_LIST")
    assert 3 == tap.count("HEARTBEAT")
    assert 0 == tap.count("MISSION_ITEM_INT")
