"""The sweep reader: binning, blocked bits, staleness, ground returns, TTC, change notification."""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator
from dataclasses import replace

import pytest

from pathguard.configuration import LidarConfig
from pathguard.drivers.base import DriverStatus, Reading
from pathguard.sensing import Attitude, SweepReader

DIRS = {"head": (0.0, 0.0), "up": (0.0, 45.0), "down": (0.0, -45.0), "left": (-45.0, 0.0), "right": (45.0, 0.0)}


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def feed(reader: SweepReader, clock: Clock, sector: str, ranges: list[float | None], dt: float = 0.002) -> None:
    az, el = DIRS[sector]
    for r in ranges:
        clock.t += dt
        reader.update(Reading(clock.t, az, el, r, 100.0))


def make(**cfg: object) -> tuple[SweepReader, Clock]:
    clock = Clock()
    config = replace(LidarConfig(), **cfg)  # type: ignore[arg-type]
    return SweepReader(config, clock=clock), clock


def test_readings_bin_into_the_nearest_sector_window() -> None:
    """Directions within a sector's half-width belong to it; outside every window to none."""
    reader, _ = make()
    assert ("head", "right", "down", None) == (reader.sector_for(5.0, -5.0), reader.sector_for(50.0, 3.0),
                                               reader.sector_for(-2.0, -40.0), reader.sector_for(90.0, 0.0))


def test_blocked_after_debounce_and_reported_in_table_order() -> None:
    """Three readings under 20 m block 'left'; the Table 1 bits read left right up down head."""
    reader, clock = make()
    feed(reader, clock, "left", [12.0, 12.0])
    assert "00000" == reader.sweep.bits
    feed(reader, clock, "left", [12.0])
    assert "10000" == reader.sweep.bits
    assert 12.0 == reader.sweep["left"].range_m


def test_a_block_that_cleared_is_still_reported_once_by_blocked_recently() -> None:
    """A display redrawn at 4 Hz sees a head blocked for 10 ms: once, with the range it blocked at."""
    reader, clock = make(clear_hysteresis_m=0.0)
    feed(reader, clock, "head", [12.0, 12.0, 12.0])
    feed(reader, clock, "head", [40.0, 40.0, 40.0])
    assert "00000" == reader.sweep.bits
    assert {"head": 12.0} == reader.blocked_recently()
    assert {} == reader.blocked_recently()
    feed(reader, clock, "left", [8.0, 8.0, 8.0])
    assert {"left": 8.0} == reader.blocked_recently() == reader.blocked_recently()  # still blocked: still shown


def test_a_block_held_after_its_return_has_gone_keeps_the_range_it_blocked_at() -> None:
    """The head blocks at 12 m, then meets nothing while the block is held: the display shows 12 m, not '-'
    (a figure6 flight at speedup 25 drew HEAD[-] for its one blocked line)."""
    reader, clock = make()
    feed(reader, clock, "head", [14.0, 13.0, 12.0, None])
    blocked = reader.blocked_recently()
    assert {"head"} <= blocked.keys() and 12.0 == blocked["head"], (reader.sweep["head"], blocked)


def test_snapshot_is_immutable_and_replaced() -> None:
    """A Sweep held by the decision task does not change when new readings arrive."""
    reader, clock = make()
    feed(reader, clock, "head", [30.0])
    held = reader.sweep
    feed(reader, clock, "head", [5.0] * 3)
    assert (30.0, False) == (held["head"].range_m, held["head"].blocked)
    assert (5.0, True) == (reader.sweep["head"].range_m, reader.sweep["head"].blocked)
    with pytest.raises(AttributeError):
        held.seq = 0  # type: ignore[misc]


def test_snapshot_carries_the_causing_reading_time() -> None:
    """Each update records the t_monotonic of the reading that caused it."""
    reader, clock = make()
    feed(reader, clock, "up", [30.0])
    assert clock.t == reader.sweep.reading_t


def test_direction_without_valid_reading_for_stale_ms_is_unhealthy() -> None:
    """After stale_ms without a reading a direction is invalid and listed as unhealthy."""
    reader, clock = make(stale_ms=100.0)
    for name in DIRS:
        feed(reader, clock, name, [30.0])
    assert () == reader.sweep.health.unhealthy_sectors
    clock.t += 0.05
    feed(reader, clock, "head", [30.0])
    clock.t += 0.07
    reader.tick()
    assert ("up", "down", "left", "right") == reader.sweep.health.unhealthy_sectors
    assert reader.sweep["head"].valid
    assert not reader.sweep["up"].valid
    assert not reader.sweep.healthy


def test_nan_and_negative_ranges_are_invalid_and_ignored() -> None:
    """NaN, infinite and negative ranges are counted as invalid_range and change nothing."""
    reader, clock = make()
    feed(reader, clock, "head", [5.0, 5.0])
    feed(reader, clock, "head", [math.nan, -1.0, math.inf])
    feed(reader, clock, "head", [5.0])
    assert 3 == reader.errors["invalid_range"]
    assert reader.sweep["head"].blocked


def test_beyond_max_range_is_no_return() -> None:
    """A range above max_range_m counts as nothing seen (clear)."""
    reader, clock = make(max_range_m=40.0)
    feed(reader, clock, "head", [45.0])
    assert reader.sweep["head"].range_m is None


def test_down_sector_ignores_ground_returns() -> None:
    """At 20 m above ground, level, the down beam's 28 m ground return never blocks; a 10 m one does."""
    clock = Clock()
    reader = SweepReader(replace(LidarConfig(), block_range_m=30.0), clock=clock,
                         attitude=lambda: Attitude(20.0, 0.0, 0.0))
    feed(reader, clock, "down", [28.3] * 5)
    assert (False, True) == (reader.sweep["down"].blocked, reader.sweep["down"].ground)
    assert 5 == reader.ground_returns
    feed(reader, clock, "down", [10.0] * 3)
    assert reader.sweep["down"].blocked


def test_ground_return_depends_on_pitch() -> None:
    """Nose up 45 deg the down beam is level, so a 28 m return there is an obstacle."""
    clock = Clock()
    reader = SweepReader(replace(LidarConfig(), block_range_m=30.0), clock=clock,
                         attitude=lambda: Attitude(20.0, 45.0, 0.0))
    feed(reader, clock, "down", [28.3] * 3)
    assert reader.sweep["down"].blocked


def test_ttc_mode_threshold_follows_airspeed() -> None:
    """With block_mode='ttc', 2 s at 25 m/s blocks the head at 40 m; at 10 m/s it does not."""
    clock = Clock()
    speed = {"v": 25.0}
    reader = SweepReader(replace(LidarConfig(), block_mode="ttc", block_ttc_s=2.0, max_range_m=100.0),
                         clock=clock, airspeed=lambda: speed["v"])
    feed(reader, clock, "head", [40.0] * 3)
    assert reader.sweep["head"].blocked
    speed["v"] = 10.0
    feed(reader, clock, "head", [40.0] * 3)
    assert not reader.sweep["head"].blocked


def test_turn_mode_blocks_the_head_where_a_turn_must_begin() -> None:
    """With block_mode='turn' the head blocks at the distance a turn needs now (35 m at speed), never
    closer than block_range_m (20 m when slow), and the side sectors keep block_range_m."""
    clock = Clock()
    need = {"m": 35.0}
    reader = SweepReader(replace(LidarConfig(), block_mode="turn"), clock=clock, avoid_distance=lambda: need["m"])
    feed(reader, clock, "head", [34.0] * 3)
    feed(reader, clock, "left", [34.0] * 3)
    assert (True, False) == (reader.sweep["head"].blocked, reader.sweep["left"].blocked)
    feed(reader, clock, "head", [None] * 3)
    need["m"] = 5.0
    feed(reader, clock, "head", [25.0] * 3)
    assert not reader.sweep["head"].blocked
    feed(reader, clock, "head", [19.0] * 3)
    assert reader.sweep["head"].blocked


def test_broken_vehicle_sources_do_not_stop_sensing() -> None:
    """An attitude source that raises is counted and the reading is still used."""
    clock = Clock()

    def broken() -> Attitude:
        raise RuntimeError("no telemetry")

    reader = SweepReader(LidarConfig(), clock=clock, attitude=broken)
    feed(reader, clock, "down", [5.0] * 3)
    assert reader.sweep["down"].blocked
    assert 3 == reader.errors["attitude_error"]


class ListDriver:
    """A driver whose readings come from a list, then a failure, for run() tests."""

    def __init__(self, readings: list[Reading], fail: bool = False) -> None:
        self.status = DriverStatus(connected=True)
        self._readings = readings
        self.fail = fail
        self.calls = 0

    async def readings(self) -> AsyncIterator[Reading]:
        self.calls += 1
        for r in self._readings:
            await asyncio.sleep(0)
            yield r
        if self.fail:
            raise OSError("device exploded")
        await asyncio.Event().wait()

    async def close(self) -> None:
        pass


async def test_changed_wakes_on_next_snapshot_and_bits_only_on_bit_change() -> None:
    """changed() returns the next snapshot; changed(bits_only=True) sleeps through readings until a bit flips."""
    reader = SweepReader(LidarConfig())
    waiter = asyncio.create_task(reader.changed())
    await asyncio.sleep(0)
    for name in DIRS:
        reader.update(Reading(time.monotonic(), *DIRS[name], 30.0, 1.0))
    first = await asyncio.wait_for(waiter, 1.0)
    assert 1 < first.seq
    bits_waiter = asyncio.create_task(reader.changed(bits_only=True))
    await asyncio.sleep(0)
    reader.update(Reading(time.monotonic(), 0.0, 0.0, 25.0, 1.0))
    reader.update(Reading(time.monotonic(), 0.0, 0.0, 5.0, 1.0))
    await asyncio.sleep(0.01)
    assert not bits_waiter.done()
    reader.update(Reading(time.monotonic(), 0.0, 0.0, 5.0, 1.0))
    reader.update(Reading(time.monotonic(), 0.0, 0.0, 5.0, 1.0))
    got = await asyncio.wait_for(bits_waiter, 1.0)
    assert "00001" == got.bits


async def test_bits_only_returns_the_snapshot_of_the_change_not_a_later_one() -> None:
    """The decision's latency starts at the reading that flipped the bit: readings after it do not
    move reading_t, and a change made before the call (after_seq older) is not missed."""
    reader, clock = make()
    seq = reader.sweep.seq
    feed(reader, clock, "head", [5.0, 5.0, 5.0])
    flip_t = clock.t
    feed(reader, clock, "head", [5.0] * 20)
    got = await asyncio.wait_for(reader.changed(seq, bits_only=True), 1.0)
    assert ("00001", flip_t) == (got.bits, got.reading_t)
    assert clock.t == reader.sweep.reading_t  # the current snapshot has the newest reading
    assert 5.0 == reader.sweep["head"].range_m


def test_snapshots_are_built_only_when_a_bit_changes_or_someone_reads() -> None:
    """Readings that change no bit leave the snapshot unbuilt until it is read."""
    reader, clock = make()
    feed(reader, clock, "head", [30.0])
    built = reader.sweep.seq
    feed(reader, clock, "head", [31.0, 32.0, 33.0])
    assert built + 1 == reader.sweep.seq
    assert 33.0 == reader.sweep["head"].range_m
    feed(reader, clock, "head", [4.0, 4.0, 4.0])  # the third blocks head: built at once
    assert "00001" == reader._sweep.bits


async def test_run_survives_a_failing_driver_stream() -> None:
    """An exception from the driver's stream is counted and the stream is restarted."""
    now = asyncio.get_running_loop().time()
    driver = ListDriver([Reading(now, 0.0, 0.0, 30.0, 1.0)], fail=True)
    reader = SweepReader(LidarConfig())
    task = asyncio.create_task(reader.run(driver))
    await asyncio.sleep(0.35)
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task
    assert driver.calls >= 2
    assert reader.errors["reader_exception"] >= 2


def test_an_aimed_reading_bins_by_its_place_in_the_pattern_and_keeps_its_true_azimuth() -> None:
    """Head aimed 25 degrees right (a crab) is read at azimuth 25, outside head's own window: the aim it
    carries puts it back in head, and the sector keeps the azimuth it was taken at for mapping."""
    reader, clock = make()
    assert reader.sector_for(25.0, 0.0) is None
    for _ in range(3):
        clock.t += 0.002
        reader.update(Reading(clock.t, 25.0, 0.0, 12.0, 100.0, 25.0))
    sweep = reader.sweep
    assert "00001" == sweep.bits
    assert (12.0, 25.0) == (sweep["head"].range_m, sweep["head"].azimuth_deg)
    clock.t += 0.002
    reader.update(Reading(clock.t, 20.0, 0.0, 12.0, 100.0, 65.0))  # left's slot aimed 65 right: left, not head
    assert 20.0 == reader.sweep["left"].azimuth_deg


def test_each_part_of_a_window_keeps_its_own_latest_return() -> None:
    """Head's fan at -12, 0 and +12 degrees: the sector's state holds each part's latest return, left to right,
    so a tower met only left of the nose is told apart from one across the track."""
    reader, clock = make()
    for az, r in ((0.0, None), (-12.0, 30.0), (0.0, None), (12.0, None), (0.0, 33.0)):
        clock.t += 0.002
        reader.update(Reading(clock.t, az, 0.0, r, 100.0))
    rays = reader.sweep["head"].rays
    assert [(-1, -12.0, 30.0), (0, 0.0, 33.0), (1, 12.0, None)] == [tuple(r) for r in rays]
    clock.t += 1.0  # older than stale_ms: no longer told
    reader.tick()
    assert () == reader.sweep["head"].rays
