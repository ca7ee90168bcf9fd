"""TFmini and SF45/B drivers on real pseudo-terminals fed by vendor-byte emulators."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import os
import struct
from pathlib import Path

import pytest

from pathguard.configuration import LidarConfig
from pathguard.drivers.base import LidarDriver, Reading
from pathguard.drivers.benewake import TFminiDriver
from pathguard.drivers.lightware import MSG_STREAM, MSG_UPDATE_RATE, SF45BDriver
from pathguard.drivers.pointing import PointingSchedule
from pathguard.sim.emulators import Pty, SF45BEmulator, TFminiEmulator


async def collect(driver: LidarDriver, n: int, timeout_s: float = 5.0) -> list[Reading]:
    out: list[Reading] = []

    async def run() -> None:
        async for r in driver.readings():
            out.append(r)
            if len(out) >= n:
                return

    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(run(), timeout_s)
    await driver.close()
    return out


@pytest.mark.parametrize("rate_hz", [500, 1000])
async def test_tfmini_streams_at_the_feeder_rate(pty: Pty, rate_hz: int) -> None:
    """At 500 and 1000 frames/s every frame arrives as a reading with its distance, in order."""
    emu = TFminiEmulator(pty.master, rate_hz=rate_hz, distance_cm=lambda k: 100 + k % 1000)
    emu.start()
    try:
        driver = TFminiDriver(pty.path, model="tfmini-s")
        readings = await collect(driver, rate_hz // 2)
    finally:
        emu.stop()
    assert rate_hz // 2 == len(readings)
    cms = [round(r.range_m * 100) for r in readings if r.range_m is not None]
    steps = {(b - a) % 1000 for a, b in itertools.pairwise(cms)}
    assert {1} == steps
    span = readings[-1].t_monotonic - readings[0].t_monotonic
    assert 0.5 * rate_hz < (len(readings) - 1) / span < 1.5 * rate_hz
    assert {} == dict(driver.status.errors)


async def test_tfmini_sets_frame_rate_and_reads_it_back(pty: Pty, wait_for) -> None:
    """At start-up the driver sends the 0x5A frame-rate command and records the echoed rate."""
    emu = TFminiEmulator(pty.master, rate_hz=100)
    emu.start()
    try:
        driver = TFminiDriver(pty.path, model="tfmini-s", rate_hz=500)
        task = asyncio.create_task(collect(driver, 10_000, timeout_s=3.0))
        assert await wait_for(lambda: driver.configured_rate_hz is not None)
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        await driver.close()
    finally:
        emu.stop()
    assert 500 == driver.configured_rate_hz
    assert [bytes.fromhex("5A0603F40158")] == emu.commands[:1]
    assert 500.0 == emu.rate_hz


async def test_original_tfmini_without_command_replies_still_streams(pty: Pty) -> None:
    """A sensor that never answers 0x5A commands is counted as config_no_reply and still read."""
    emu = TFminiEmulator(pty.master, rate_hz=200, answers_commands=False)
    emu.start()
    try:
        driver = TFminiDriver(pty.path, model="tfmini", rate_hz=100, reply_timeout_s=0.05)
        readings = await collect(driver, 100)
    finally:
        emu.stop()
    assert 100 == len(readings)
    assert 3 == driver.status.errors["config_no_reply"]
    assert driver.configured_rate_hz is None


async def pointed_readings(pty: Pty, schedule: PointingSchedule, n: int) -> list[Reading]:
    """``n`` readings of a TFmini at 500 Hz on ``pty``, pointed by ``schedule``."""
    emu = TFminiEmulator(pty.master, rate_hz=500)
    emu.start()
    try:
        return await collect(TFminiDriver(pty.path, schedule=schedule), n)
    finally:
        emu.stop()


async def test_schedule_gives_each_reading_its_direction(pty: Pty) -> None:
    """Readings take the pointing schedule's direction at their arrival time."""
    cfg = LidarConfig()
    schedule = PointingSchedule(cfg.sectors, 0.01)
    readings = await pointed_readings(pty, schedule, 200)
    expected = [(schedule.at(r.t_monotonic).azimuth_deg, schedule.at(r.t_monotonic).elevation_deg) for r in readings]
    assert expected == [(r.azimuth_deg, r.elevation_deg) for r in readings]
    assert len({(r.azimuth_deg, r.elevation_deg) for r in readings}) >= 4


async def test_an_aimed_schedule_turns_every_reading_and_says_by_how_much(pty: Pty) -> None:
    """A pointer aimed 20 degrees right turns the whole pattern: each reading's azimuth is its direction's
    plus the aim, and carries the aim, so it still bins into its own sector."""
    cfg = LidarConfig()
    schedule = PointingSchedule(cfg.sectors, 0.01, aim_limit_deg=30.0)
    assert 20.0 == schedule.aim(20.0)
    readings = await pointed_readings(pty, schedule, 100)
    assert {20.0} == {r.aim_deg for r in readings}
    assert [cfg.sectors[schedule.at(r.t_monotonic).name].azimuth_deg + 20.0 for r in readings] == [
        r.azimuth_deg for r in readings]
    assert {-25.0, 20.0, 65.0} <= {r.azimuth_deg for r in readings}


async def test_garbage_and_bad_checksums_on_the_wire_are_counted(pty: Pty, wait_for) -> None:
    """Bytes written between frames are counted by kind and the good frames still arrive."""
    good = b"".join(TFminiEmulator(pty.master).frame(k) for k in range(5))
    bad = bytearray(good[:9])
    bad[8] ^= 1
    driver = TFminiDriver(pty.path)
    task = asyncio.create_task(collect(driver, 10, timeout_s=3.0))
    assert await wait_for(lambda: driver.status.connected)
    await asyncio.sleep(0.05)
    os.write(pty.master, b"\x00\x11\x22" + bytes(bad) + good + good)
    readings = await task
    assert 10 == len(readings)
    assert 1 == driver.status.errors["bad_checksum"]
    assert driver.status.errors["garbage_bytes"] >= 3


async def test_missing_device_at_start_then_plugged_in(tmp_path: Path) -> None:
    """A port that does not exist yet reads as disconnected, is retried, and is used once it appears."""
    link = tmp_path / "ttyLIDAR"
    driver = TFminiDriver(str(link))
    task = asyncio.create_task(collect(driver, 50, timeout_s=6.0))
    await asyncio.sleep(0.3)
    assert not driver.status.connected
    assert driver.status.errors["port_missing"] >= 2
    pty = Pty.open()
    emu = TFminiEmulator(pty.master, rate_hz=500)
    emu.start()
    try:
        link.symlink_to(pty.path)
        readings = await task
    finally:
        emu.stop()
        pty.close()
    assert 50 == len(readings)
    assert 1 == driver.status.connects


async def test_port_disappearing_mid_stream_and_returning(tmp_path: Path, wait_for) -> None:
    """Unplugging (pty master closed, device node removed) marks the driver disconnected; on replug it resumes."""
    link = tmp_path / "ttyUSB0"
    first = Pty.open()
    link.symlink_to(first.path)
    emu = TFminiEmulator(first.master, rate_hz=500, distance_cm=lambda k: 300)
    emu.start()
    driver = TFminiDriver(str(link))
    readings: list[Reading] = []

    async def consume() -> None:
        async for r in driver.readings():
            readings.append(r)

    task = asyncio.create_task(consume())
    try:
        assert await wait_for(lambda: len(readings) >= 50)
        emu.stop()
        first.close()
        link.unlink()
        assert await wait_for(lambda: not driver.status.connected)
        assert driver.status.errors["port_lost"] >= 1
        second = Pty.open()
        emu2 = TFminiEmulator(second.master, rate_hz=500, distance_cm=lambda k: 700)
        emu2.start()
        try:
            link.symlink_to(second.path)
            assert await wait_for(lambda: any(r.range_m == 7.0 for r in readings))
        finally:
            emu2.stop()
            second.close()
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        await driver.close()
    assert 2 == driver.status.connects
    assert {3.0, 7.0} == {r.range_m for r in readings}


@pytest.mark.parametrize("rate_hz", [500, 1000])
async def test_sf45b_configures_then_streams_distance_and_angle(pty: Pty, rate_hz: int) -> None:
    """The SF45/B driver writes rate, fields and stream, and yields distance with the sensor's yaw."""
    emu = SF45BEmulator(pty.master, distance_cm=lambda k: 1000 + k % 100, sweep_deg=40.0)
    emu.start()
    try:
        driver = SF45BDriver(pty.path, rate_hz=rate_hz)
        readings = await collect(driver, rate_hz // 2)
    finally:
        emu.stop()
    assert rate_hz // 2 == len(readings)
    assert float(rate_hz) == emu.rate_hz
    assert {MSG_UPDATE_RATE: driver.update_rate, MSG_STREAM: 5} == {
        k: emu.state[k] for k in (MSG_UPDATE_RATE, MSG_STREAM)}
    assert all(10.0 <= r.range_m < 11.0 for r in readings if r.range_m is not None)
    azimuths = [r.azimuth_deg for r in readings]
    assert -40.0 <= min(azimuths) < -30.0
    assert 30.0 < max(azimuths) <= 40.0


async def test_sf45b_resends_configuration_until_read_back_matches(pty: Pty) -> None:
    """Writes the sensor ignores are re-sent (config_retry counted) until every read-back matches."""
    emu = SF45BEmulator(pty.master, ignore_writes=4)
    emu.start()
    try:
        driver = SF45BDriver(pty.path, rate_hz=1000, retry_s=0.05)
        readings = await collect(driver, 20)
    finally:
        emu.stop()
    assert 20 == len(readings)
    assert driver.status.errors["config_retry"] >= 1
    writes = [p for p in emu.requests if p.write]
    assert len(writes) >= 6


async def test_sf45b_special_distances(pty: Pty) -> None:
    """Distances below 0.2 m or above 50 m are 'no return'; negative ones are invalid_range."""
    codes = [1500, 5, 6000, -3]
    emu = SF45BEmulator(pty.master, distance_cm=lambda k: codes[k % 4], sweep_deg=10.0)
    emu.start()
    try:
        driver = SF45BDriver(pty.path, rate_hz=500)
        readings = await collect(driver, 30)
    finally:
        emu.stop()
    assert {15.0, None} == {r.range_m for r in readings}
    assert driver.status.errors["invalid_range"] >= 8


def test_distance_packet_layout_matches_emulator() -> None:
    """The emulator's DISTANCE_DATA_CM payload is int16 distance then int16 angle (centidegrees)."""
    frame = SF45BEmulator(-1, distance_cm=lambda k: 1234, sweep_deg=45.0).frame(0)
    assert (1234, -4500) == struct.unpack("<hh", frame[4:8])
