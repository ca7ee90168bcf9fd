"""Surface-to-PWM mapping, URL parsing and the id rules of the shared link."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.aircraft import Aircraft
from pathguard.errors import ConfigError
from pathguard.flight_model import eas2tas
from pathguard.link.state import VehicleState
from pathguard.link.surfaces import RcMap, SurfaceCommand, command_pwm, override_channels, release_channels
from pathguard.link.transport import Endpoint, parse_url
from pathguard.link.wire import Wire


def test_full_deflections_are_full_stick() -> None:
    """Limits map to 1000/2000 us: aileron +40 right, elevator -30 (up) low, rudder -30 left, throttle %."""
    pwm = command_pwm(SurfaceCommand(aileron_deg=40, elevator_deg=-30, rudder_deg=-30, throttle_pct=100), RcMap())
    assert {1: 2000, 2: 1000, 4: 1000, 3: 2000} == pwm


def test_deflections_scale_and_clamp() -> None:
    """Half a limit is half stick; beyond the limit is clamped; throttle clamps to 0..100 %."""
    pwm = command_pwm(SurfaceCommand(aileron_deg=-20, elevator_deg=45, throttle_pct=-5), RcMap())
    assert {1: 1250, 2: 2000, 3: 1000} == pwm


def test_rcmap_moves_the_channels() -> None:
    """RCMAP_* decides which channel carries each surface."""
    pwm = command_pwm(SurfaceCommand(aileron_deg=0, rudder_deg=15), RcMap(roll=2, pitch=1, throttle=3, yaw=5))
    assert {2: 1500, 5: 1750} == pwm


def test_rcmap_rejects_duplicate_channels() -> None:
    """Two surfaces on one channel is refused."""
    with pytest.raises(ValueError, match="distinct"):
        RcMap(roll=1, pitch=1)


def test_untouched_channels_are_left_alone() -> None:
    """chan1..8 not commanded read 65535 (ignore), chan9..18 read 0 (ignore): the mode channel stays."""
    raw = override_channels({1: 1700})
    assert [1700, *[65535] * 7, *[0] * 10] == raw


def test_release_gives_back_only_held_channels() -> None:
    """Release writes 0 on the held channels and 65535 on the rest."""
    raw = release_channels({1, 3})
    assert [0, 65535, 0, *[65535] * 5, *[0] * 10] == raw


@pytest.mark.parametrize(("url", "expected"), [
    ("udpin://0.0.0.0:14550", Endpoint("udpin", host="0.0.0.0", port=14550)),
    ("udpout://127.0.0.1:14551", Endpoint("udpout", host="127.0.0.1", port=14551)),
    ("tcpout://127.0.0.1:5760", Endpoint("tcpout", host="127.0.0.1", port=5760)),
    ("serial:///dev/ttyAMA0:921600", Endpoint("serial", device="/dev/ttyAMA0", baud=921600)),
])
def test_urls_parse(url: str, expected: Endpoint) -> None:
    """The MAVSDK URL forms of the config parse into endpoints."""
    assert expected == parse_url(url)


@pytest.mark.parametrize("url", ["udpin://:14550", "serial:///dev/ttyUSB0", "bogus://x:1", "14550"])
def test_bad_urls_name_the_key(url: str) -> None:
    """A bad URL is a ConfigError naming autopilot.url and the value."""
    with pytest.raises(ConfigError, match=r"autopilot\.url"):
        parse_url(url)


def test_wire_never_sends_heartbeat_or_gcs_id_except_rc_override() -> None:
    """HEARTBEAT is never sent by pymavlink, and only RC_CHANNELS_OVERRIDE may use the GCS id."""
    wire = Wire(Endpoint("udpout", host="127.0.0.1", port=9), system_id=1, component_id=195, gcs_system_id=255)
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0, 3)
    with pytest.raises(ValueError, match="HEARTBEAT"):
        wire.send(hb)
    text = mavlink.MAVLink_statustext_message(6, b"x", 0, 0)
    with pytest.raises(ValueError, match="only RC_CHANNELS_OVERRIDE"):
        wire.send(text, as_gcs=True)


def test_serial_transport_moves_bytes_both_ways() -> None:
    """The serial transport (real pyserial on a pseudo-terminal) delivers reads and writes."""
    import os
    import pty
    import threading

    from pathguard.link.transport import open_transport

    master, slave = pty.openpty()
    got: list[bytes] = []
    arrived = threading.Event()

    def on_bytes(data: bytes) -> None:
        got.append(data)
        if len(b"".join(got)) >= 7:
            arrived.set()

    transport = open_transport(Endpoint("serial", device=os.ttyname(slave), baud=57600), on_bytes)
    try:
        os.write(master, b"\xfd\x09hello")
        assert arrived.wait(2.0)
        transport.send(b"world")
        assert b"world" == os.read(master, 5)
    finally:
        transport.close()
        os.close(master)
        os.close(slave)
    assert b"\xfd\x09hello" == b"".join(got)


@pytest.mark.parametrize("flown_pct", [30.0, 45.0, 85.0, float("nan")])
def test_table_1_throttle_is_a_change_on_the_throttle_flown(flown_pct: float) -> None:
    """For every one of the 32 rows, the throttle PWM is the flown throttle plus the row's change
    (TRIM_THROTTLE's 45 % when none is reported), clamped to full; a row with no change leaves the
    throttle channel to the autopilot. A climb never asks for less throttle than is flown."""
    import math

    from pathguard.decision.table import DecisionTable
    from pathguard.link.surfaces import TRIM_THROTTLE_PCT, throttle_after_change

    base = TRIM_THROTTLE_PCT if math.isnan(flown_pct) else flown_pct
    for row in DecisionTable().rows.values():
        s = row.surfaces
        throttle = throttle_after_change(s.throttle_pct, flown_pct)
        cmd = SurfaceCommand(s.aileron_deg, s.elevator_deg, s.rudder_deg, throttle)
        pwm = command_pwm(cmd, RcMap())
        if s.throttle_pct == 0.0:
            assert 3 not in pwm, row
            continue
        want = min(100.0, base + s.throttle_pct)
        assert round(1000 + want * 10) == pwm[3], row
        if row.decision in ("climb", "sharp_climb"):
            assert pwm[3] >= round(1000 + base * 10)


def test_a_turn_is_sized_for_the_air_it_flies_in_not_the_slower_groundspeed_of_a_crosswind_or_gust() -> None:
    """Crabbed in a 5 m/s crosswind at 10 m/s the aircraft closes at 8.7 m/s over the ground (6.8 in a gust), but
    it turns in the air at 10: the head's block distance sized at the groundspeed was 4-9 m short, so a tower
    on the track was turned from late. A tailwind closes faster than the airspeed, and the groundspeed holds."""
    aircraft = Aircraft()
    level = {"alt_amsl_m": 0.0, "airspeed_m_s": 10.0}  # sea level: true airspeed is the equivalent one
    crab = VehicleState(groundspeed_m_s=6.75, **level)
    tail = VehicleState(groundspeed_m_s=13.0, **level)
    assert crab.turn_speed_m_s() == pytest.approx(10.0) and tail.turn_speed_m_s() == 13.0
    assert aircraft.avoid_distance_m(crab.turn_speed_m_s(), 15.0) - aircraft.avoid_distance_m(6.75, 15.0) > 5.0
    high = VehicleState(groundspeed_m_s=6.75, airspeed_m_s=10.0, alt_amsl_m=3000.0)
    assert high.turn_speed_m_s() == pytest.approx(10.0 * eas2tas(3000.0))  # thinner air: a faster true airspeed
    assert math.isnan(VehicleState().turn_speed_m_s())
    assert VehicleState(groundspeed_m_s=9.0).turn_speed_m_s() == 9.0  # no airspeed reading: the groundspeed
