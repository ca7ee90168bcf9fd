"""The simulated LIDAR: a LidarDriver ray-casting the five directions from a pose."""

from __future__ import annotations

import asyncio
import math
import statistics

import numpy as np

from pathguard.configuration import LidarConfig
from pathguard.drivers.base import LidarDriver
from pathguard.sim.lidar import Pose, SimLidar, static_world_driver
from pathguard.sim.scenario import load_scenario
from pathguard.sim.world import Cylinder, World

CFG = LidarConfig()
TOWER = World([Cylinder(0.0, 30.0, 5.0, 40.0, 60.0)])  # short: the up and down beams pass it
POSE = Pose(0.0, 0.0, 50.0, 0.0, 0.0, 0.0)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_is_a_lidar_driver():
    """SimLidar satisfies the LidarDriver protocol."""
    assert isinstance(SimLidar(TOWER, lambda: POSE, CFG), LidarDriver)


def test_scan_sees_the_tower_only_ahead():
    """From 25 m in front of a tower the head reads 25 m and the other directions see nothing."""
    lidar = SimLidar(TOWER, lambda: POSE, CFG)
    assert {"head": 25.0, "up": None, "down": None, "left": None, "right": None} == {
        k: (None if v is None else round(v, 6)) for k, v in lidar.scan(POSE).items()}


def test_attitude_turns_the_beams():
    """Yawed 45 deg left of the tower, the right beam points at it instead of the head."""
    lidar = SimLidar(TOWER, lambda: POSE, CFG)
    pose = Pose(0.0, 0.0, 50.0, 0.0, 0.0, -45.0)
    ranges = lidar.scan(pose)
    assert (None, 25.0) == (ranges["head"], round(ranges["right"], 6))


async def test_readings_at_rate_in_clock_time_with_noise_and_out_of_range():
    """500 readings per second of the driver's clock, head ranges noisy around truth, clear beams None."""
    clock = Clock()
    lidar = SimLidar(TOWER, lambda: POSE, CFG, clock=clock, noise_m=0.05, seed=1)
    got = []

    async def consume():
        async for r in lidar.readings():
            got.append(r)

    task = asyncio.create_task(consume())
    await asyncio.sleep(0)  # reading starts at t = 0
    for _ in range(100):
        clock.t += 0.02  # 2 s of simulated time
        await asyncio.sleep(0.003)
    await lidar.close()
    await asyncio.wait_for(task, 1.0)
    assert 1000 == round(len(got), -1)
    head = [r.range_m for r in got if r.azimuth_deg == 0.0 and r.elevation_deg == 0.0]
    assert 25.0 == round(statistics.mean(head), 1)
    assert 0.05 == round(statistics.stdev(head), 2)
    assert all(r.range_m is None for r in got if r.elevation_deg != 0.0 or r.azimuth_deg != 0.0)


def test_a_batch_is_stamped_when_handed_over_and_pointed_as_scheduled():
    """Like a hardware driver stamping receipt, a batch's readings carry the hand-over time (they are
    ranged from the pose of that moment) while each points where the schedule had the beam."""
    clock = Clock()
    lidar = SimLidar(TOWER, lambda: POSE, CFG, clock=clock, noise_m=0.0)
    clock.t = 0.05  # 25 readings due since t = 0
    batch = lidar._batch()
    assert 26 == len(batch)
    assert {0.05} == {r.t_monotonic for r in batch}
    expected = [lidar.schedule.at(float(t)) for t in (1.0 / CFG.rate_hz) * np.arange(26)]
    assert [(d.azimuth_deg, d.elevation_deg) for d in expected] == [(r.azimuth_deg, r.elevation_deg) for r in batch]


def test_pose_moves_the_range():
    """Fed a sequence of poses approaching the tower, the head range shrinks by the distance flown."""
    clock = Clock()
    lidar = SimLidar(TOWER, lambda: POSE, CFG, clock=clock, noise_m=0.0)
    heads = []
    for k in range(10):
        t = (k * 8 + 0.5) * CFG.sweep_dwell_ms / 1000.0  # inside the first (head) slot of each cycle
        r = lidar.reading_at(t, Pose(0.0, float(k), 50.0, 0.0, 0.0, 0.0))
        heads.append(round(r.range_m, 6))
    assert [25.0 - k for k in range(10)] == heads


def test_faults_stale_spike_garbage_disconnect():
    """Faults: stale yields nothing, a spike one false range, garbage counts errors, disconnect drops the port."""
    clock = Clock()
    lidar = SimLidar(World(), lambda: POSE, CFG, clock=clock, noise_m=0.0)
    clock.t = 0.1
    assert 51 == len(lidar._batch())  # readings at 0, 2, ..., 100 ms
    lidar.stale(0.1)
    clock.t = 0.15
    assert [] == lidar._batch()
    clock.t = 0.3
    lidar.spike(5.0, count=1, sector="head")
    spiked = [r.range_m for r in lidar._batch() if r.range_m is not None]
    assert [5.0] == spiked
    lidar.garbage(1.0, 0.1)
    clock.t = 0.35
    assert [] == lidar._batch()
    assert 25 == lidar.status.errors["checksum"]
    lidar.disconnect(0.1)
    assert not lidar.status.connected
    clock.t = 0.5
    lidar._batch()
    assert lidar.status.connected


def test_dropouts_are_counted_not_yielded():
    """With dropout_p, a share of readings is missing and counted as dropouts."""
    clock = Clock()
    lidar = SimLidar(TOWER, lambda: POSE, CFG, clock=clock, dropout_p=0.2, seed=5)
    clock.t = 10.0
    got = lidar._batch()
    assert 0.2 == round(lidar.status.errors["dropout"] / (len(got) + lidar.status.errors["dropout"]), 1)


def test_static_world_driver_from_a_scenario_file(repo):
    """The factory hook builds a SimLidar over a scenario's world seen from above Home."""
    cfg = LidarConfig(world=str(repo / "config" / "scenarios" / "figure6.toml"))
    lidar = static_world_driver(cfg)
    assert 1 == len(lidar.world.obstacles)
    assert round(load_scenario("figure6").initial_heading_deg(), 1) == round(lidar.pose_source().heading_deg, 1)
    assert math.isclose(50.0, lidar.pose_source().alt_rel_m)


async def test_reading_starts_when_the_consumer_does_not_when_the_driver_was_made():
    """Time between making the driver and reading it is not replayed as one burst of readings."""
    clock = Clock()
    lidar = SimLidar(TOWER, lambda: POSE, CFG, clock=clock, noise_m=0.0)
    clock.t = 10.0  # 5000 readings' worth of waiting before anyone reads
    got = []

    async def consume():
        async for r in lidar.readings():
            got.append(r)

    task = asyncio.create_task(consume())
    await asyncio.sleep(0.01)
    clock.t = 10.1
    await asyncio.sleep(0.01)
    await lidar.close()
    await asyncio.wait_for(task, 1.0)
    assert 40 <= len(got) <= 52  # 0.1 s at 500 Hz, give or take a batch edge
    assert min(r.t_monotonic for r in got) >= 10.0
