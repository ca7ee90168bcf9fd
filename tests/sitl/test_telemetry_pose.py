"""The simulated LIDAR seen from autopilot telemetry: ray casting from fed poses, latency compensation,
and a scenario placed at the autopilot's Home."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest

from pathguard.configuration import Config, LidarConfig
from pathguard.geodesy import LocalFrame
from pathguard.link.state import Home, VehicleState
from pathguard.service.daemon import MissionTargets
from pathguard.service.lidar_factory import make_lidar, with_pose_telemetry
from pathguard.service.sim_flight import scenario_targets
from pathguard.sim.home_world import HomeWorld, place_scenario
from pathguard.sim.lidar import SimLidar
from pathguard.sim.scenario import load_scenario
from pathguard.sim.telemetry_pose import MAX_CARRY_S, POSE_STREAM_HZ, STALE_S, TelemetryPose
from pathguard.sim.world import Cylinder, World

CFG = LidarConfig()
HOME = Home(-35.363261, 149.165230, 584.0)
TOWER = World([Cylinder(0.0, 100.0, 5.0, 0.0, 100.0)])  # ahead on the north axis, taller than the flight


class Clock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def state(t_s: float, e_m: float, n_m: float, heading_deg: float = 0.0, *, speed_m_s: float = 10.0,
          alt_m: float = 50.0, age_s: float = 0.0, home: Home | None = HOME) -> VehicleState:
    """A snapshot published at ``t_s`` whose position sample is ``age_s`` older."""
    return VehicleState(t_monotonic=t_s, e_m=e_m, n_m=n_m, alt_rel_m=alt_m, heading_deg=heading_deg,
                        yaw_deg=heading_deg, roll_deg=0.0, pitch_deg=0.0, groundspeed_m_s=speed_m_s,
                        position_age_s=age_s, home=home)


class Feed:
    """The link's latest state, replaced by the test as telemetry 'arrives'."""

    def __init__(self) -> None:
        self.latest: VehicleState | None = None

    def __call__(self) -> VehicleState | None:
        return self.latest


def rounded(scan: dict[str, float | None]) -> dict[str, float | None]:
    return {k: None if v is None else round(v, 2) for k, v in scan.items()}


def test_head_range_shrinks_as_telemetry_moves_towards_the_tower():
    """Flying north at a tower, head reads 95 m less the distance flown (up/down x sqrt 2), between samples too."""
    clock, feed = Clock(), Feed()
    pose = TelemetryPose(feed, clock=clock)
    lidar = SimLidar(TOWER, pose, CFG, noise_m=0.0, clock=clock)
    for k in range(10):  # samples at 10 Hz from n = 60 m; the sensor asks at 0, 40 and 80 ms after each
        feed.latest = state(k * 0.1, 0.0, 60.0 + k * 1.0)
        for dt in (0.0, 0.04, 0.08):
            clock.t = k * 0.1 + dt
            n = 60.0 + 10.0 * clock.t
            slant = (95.0 - n) * math.sqrt(2.0)  # the up and down beams, 45 deg off the nose
            slant = round(slant, 2) if slant <= CFG.max_range_m else None
            expected = {"head": round(95.0 - n, 2), "up": slant, "down": slant, "left": None, "right": None}
            assert expected == rounded(lidar.scan(pose()))


def test_tower_passes_from_no_sector_into_the_left_one():
    """Passing 12 m east of the tower, only the left beam (45 deg left of the nose) sees it, closest when abeam."""
    clock, feed = Clock(), Feed()
    pose = TelemetryPose(feed, clock=clock)
    lidar = SimLidar(TOWER, pose, CFG, noise_m=0.0, clock=clock)
    seen = {}
    for n in (60.0, 80.0, 88.0, 96.0, 110.0):
        feed.latest = state(clock.t, 12.0, n)
        seen[n] = rounded(lidar.scan(pose()))
    assert all(v is None for v in seen[60.0].values())
    assert {"head": None, "up": None, "down": None, "left": round(12.0 * math.sqrt(2.0) - 5.0, 2),
            "right": None} == seen[88.0]
    assert all(s["head"] is None and s["right"] is None for s in seen.values())
    assert all(v is None for v in seen[110.0].values())


async def test_readings_stream_carries_the_telemetry_range():
    """The driver's readings for the head direction carry the range seen from the latest telemetry pose."""
    clock, feed = Clock(), Feed()
    lidar = SimLidar(TOWER, TelemetryPose(feed, clock=clock), CFG, noise_m=0.0, clock=clock)
    feed.latest = state(0.0, 0.0, 70.0, speed_m_s=0.0)
    head = []
    stream = lidar.readings()
    async for reading in stream:
        if reading.azimuth_deg == 0.0 and reading.elevation_deg == 0.0:
            head.append(reading.range_m)
        if len(head) >= 5:
            break
        clock.t += 1.0 / lidar.rate_hz  # one reading per batch
    await stream.aclose()
    assert [25.0] * 5 == [round(r, 3) for r in head]


@pytest.mark.parametrize("speedup", [1.0, 20.0, "measured"])
def test_latency_is_compensated_along_the_track(speedup):
    """A sample 0.3 autopilot-seconds old is carried 3 m on at 10 m/s, so the head range is 3 m shorter;
    `pathguard run` passes the speedup it measures (a callable), not a number it is not told."""
    clock, feed = Clock(), Feed()
    pose = TelemetryPose(feed, speedup=(lambda: 5.0) if speedup == "measured" else speedup, clock=clock)
    lidar = SimLidar(TOWER, pose, CFG, noise_m=0.0, clock=clock)
    age_wall_s = 0.3 / pose.speedup
    clock.t = 5.0
    feed.latest = state(5.0, 0.0, 70.0, age_s=age_wall_s)  # published now, sampled age_wall_s ago
    assert 22.0 == round(lidar.scan(pose())["head"], 3)
    carried = pose()
    assert (0.0, 73.0) == (round(carried.e_m, 3), round(carried.n_m, 3))


def test_a_turn_is_extrapolated_along_its_arc():
    """Samples of a 50 m radius right turn are carried on along the circle, heading included."""
    clock, feed = Clock(), Feed()
    pose = TelemetryPose(feed, clock=clock)
    radius, speed = 50.0, 10.0
    omega = speed / radius

    def on_circle(t: float) -> tuple[float, float, float]:
        chi = omega * t
        return -radius * math.cos(chi) + radius, radius * math.sin(chi), math.degrees(chi)

    for t in (0.0, 0.1):
        e, n, h = on_circle(t)
        feed.latest = state(t, e, n, h, speed_m_s=speed)
        pose()
    clock.t = 0.6
    got = pose()
    e, n, h = on_circle(0.6)
    assert math.hypot(got.e_m - e, got.n_m - n) < 0.01
    assert abs(got.heading_deg - h) < 0.01


def test_carrying_is_bounded_and_stale_telemetry_gives_no_pose():
    """A pose is carried at most MAX_CARRY_S; after STALE_S without a sample there is no pose and no readings."""
    clock, feed = Clock(), Feed()
    pose = TelemetryPose(feed, clock=clock)
    feed.latest = state(0.0, 0.0, 0.0)
    clock.t = MAX_CARRY_S + 0.5
    assert round(10.0 * MAX_CARRY_S, 6) == round(pose().n_m, 6)
    clock.t = STALE_S + 0.1
    with pytest.raises(LookupError):
        pose()
    lidar = SimLidar(TOWER, pose, CFG, clock=clock)
    clock.t += 0.1
    assert [] == lidar._batch()
    assert lidar.status.errors["no_pose"] > 0


def test_no_home_means_no_pose():
    """Before the autopilot reports Home (SITL: ~20 s after boot) there is no pose to measure from."""
    pose = TelemetryPose(lambda: state(0.0, 0.0, 0.0, home=None), clock=Clock())
    with pytest.raises(LookupError):
        pose()


def test_enu_scenario_is_placed_at_the_autopilots_home():
    """ENU obstacles keep their offsets from whatever Home the autopilot has; geodetic ones stay put on the Earth."""
    scenario = load_scenario("figure6")
    away = Home(47.3977, 8.5456, 488.0)
    world = HomeWorld(scenario, lambda: away)
    tower = world.obstacles[0]
    assert (122.0, 87.2) == (tower.e_m, tower.n_m)
    assert world.placed
    geo = replace(scenario.obstacle[0], e_m=None, n_m=None, lat_deg=47.3980, lon_deg=8.5460)
    placed = place_scenario(replace(scenario, obstacle=(geo,)), away)
    expected = LocalFrame(away.lat_deg, away.lon_deg, away.alt_m).en(47.3980, 8.5460)
    got = placed.make_world().obstacles[0]
    assert [round(float(x), 3) for x in expected] == [round(got.e_m, 3), round(got.n_m, 3)]


def test_scenario_targets_follow_the_autopilots_home():
    """A scenario's ENU TPs land at the same offsets in the frame of a Home far from the scenario's own."""
    scenario = load_scenario("figure6")
    targets = scenario_targets(scenario)
    frame = LocalFrame(47.3977, 8.5456, 488.0)
    assert [tuple(p[:2]) for p in scenario.tp_enu()] == [tuple(map(float, xy)) for xy in targets.local_xy(frame)]
    geodetic = MissionTargets(targets.lat_deg, targets.lon_deg, targets.labels)
    assert 1000.0 < float(np.abs(geodetic.local_xy(frame)).min())  # without offsets they stay in Australia


def test_make_lidar_sees_the_world_file_from_telemetry(repo):
    """`[lidar] driver = "sim"` with a world file: the tower is seen from the telemetry pose at a far-away Home."""
    base = Config()
    cfg = replace(base, lidar=replace(base.lidar, driver="sim", world=str(repo / "config/scenarios/figure6.toml")))
    clock = Clock()
    away = Home(47.3977, 8.5456, 488.0)
    feed = Feed()
    lidar = make_lidar(cfg, feed, clock)
    feed.latest = state(time.monotonic(), 122.0, 87.2 - 30.0, speed_m_s=0.0, home=away)  # the link's clock
    assert 22.0 == round(lidar.scan(lidar.pose_source())["head"], 3)
    assert POSE_STREAM_HZ == with_pose_telemetry(cfg).autopilot.stream_rate_hz
    assert cfg.autopilot.stream_rate_hz == with_pose_telemetry(replace(cfg, lidar=replace(cfg.lidar, driver="tfmini"))
                                                               ).autopilot.stream_rate_hz
