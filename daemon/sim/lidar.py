"""Simulated LIDAR: one rangefinder, motorized through the five directions, ray-cast against a world.

It implements ``LidarDriver`` like the hardware drivers. Each reading takes its direction from
the ``PointingSchedule`` at the time it is taken and its ray from the pose the ``pose_source``
returns then (the built-in simulator's truth, or poses from autopilot telemetry). Readings come
at ``rate_hz`` in the driver's ``clock`` (simulated time when the simulator runs faster than
real time), ``range_m`` is None beyond ``max_range_m`` (the sensor saw no return), noise is
Gaussian and a dropped reading is counted, not yielded. Fault hooks (``stale``, ``disconnect``,
``garbage``, ``spike``) let the fault-injection suite break it on purpose.
"""

from __future__ import annotations

import asyncio
import math
import random
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pathguard.configuration import SECTOR_NAMES, LidarConfig
from pathguard.drivers.base import DriverStatus, Reading
from pathguard.drivers.pointing import PointingSchedule
from pathguard.geodesy import body_to_enu
from pathguard.logs import get_logger

log = get_logger("drivers.sim_lidar")

POLL_S = 0.002  # wall time between batches of readings
MAX_BATCH = 5000  # readings generated per batch at most (a stalled clock jump is not replayed whole)


class Pose(NamedTuple):
    """Where the sensor's aircraft is: ENU metres around Home (up = altitude above Home), attitude in degrees."""

    e_m: float
    n_m: float
    alt_rel_m: float
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    heading_deg: float = 0.0


def pose_of(obj: Any) -> Pose:
    """A Pose from anything with the same attribute names (e.g. the simulator's SimTruth)."""
    if isinstance(obj, Pose):
        return obj
    return Pose(float(obj.e_m), float(obj.n_m), float(obj.alt_rel_m), float(obj.roll_deg), float(obj.pitch_deg),
                float(obj.heading_deg))


def ray_direction(pose: Pose, azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """ENU unit vector of a body-frame direction (azimuth clockwise from the nose, elevation up)."""
    return ray_directions(pose, np.array([azimuth_deg]), np.array([elevation_deg]))[0]


def ray_directions(pose: Pose, azimuth_deg: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    return body_to_enu(azimuth_deg, elevation_deg, pose.roll_deg, pose.pitch_deg, pose.heading_deg)


@dataclass
class _Window:
    until: float = -math.inf

    def active(self, t: float) -> bool:
        return t < self.until


class SimLidar:
    """``LidarDriver`` over a ``World``: ``readings()`` yields until cancelled; ``close()`` stops it."""

    def __init__(self, world: Any, pose_source: Callable[[], Any], lidar_cfg: LidarConfig, *,
                 rate_hz: float | None = None, noise_m: float = 0.02, dropout_p: float = 0.0, seed: int = 0,
                 clock: Callable[[], float] = time.monotonic, max_range_m: float | None = None,
                 schedule: PointingSchedule | None = None) -> None:
        self.world = world
        self.pose_source = pose_source
        self.config = lidar_cfg
        self.rate_hz = float(rate_hz if rate_hz is not None else lidar_cfg.rate_hz)
        if self.rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        self.noise_m = noise_m
        self.dropout_p = dropout_p
        self.max_range_m = float(max_range_m if max_range_m is not None else lidar_cfg.max_range_m)
        self.clock = clock
        self._rng = random.Random(seed)
        t0 = clock()
        self.schedule = schedule or PointingSchedule(lidar_cfg.sectors, lidar_cfg.sweep_dwell_ms / 1000.0, t0=t0,
                                                     aim_limit_deg=lidar_cfg.aim_limit_deg,
                                                     fan_deg=lidar_cfg.head_fan_deg)
        self.status = DriverStatus(connected=True)
        self.status._window_t = t0  # the status rate window counts in this driver's clock
        self._next_t = t0
        self._closed = False
        self._stale = _Window()
        self._disconnected = _Window()
        self._garbage = _Window()
        self._garbage_ratio = 0.0
        self._spikes: list[tuple[float, str | None]] = []

    # -- fault hooks -----------------------------------------------------------------------------

    def stale(self, duration_s: float) -> None:
        """No readings for ``duration_s`` (clock time) while the port stays open."""
        self._stale.until = self.clock() + duration_s

    def disconnect(self, duration_s: float) -> None:
        """The port vanishes for ``duration_s``: no readings and ``status.connected`` False."""
        self._disconnected.until = self.clock() + duration_s
        self.status.connected = False

    def garbage(self, ratio: float, duration_s: float) -> None:
        """A fraction ``ratio`` of readings arrive corrupt (counted as checksum errors, not yielded)."""
        self._garbage_ratio = max(0.0, min(1.0, ratio))
        self._garbage.until = self.clock() + duration_s

    def spike(self, range_m: float, count: int = 1, sector: str | None = None) -> None:
        """The next ``count`` readings (in ``sector`` only, if given) report ``range_m``: false obstacles."""
        self._spikes.extend([(range_m, sector)] * count)

    # -- synchronous queries ---------------------------------------------------------------------

    def true_range(self, pose: Any, azimuth_deg: float, elevation_deg: float) -> float | None:
        """The exact range along one body-frame direction from ``pose`` (no noise, no faults)."""
        p = pose_of(pose)
        return self.world.raycast((p.e_m, p.n_m, p.alt_rel_m), ray_direction(p, azimuth_deg, elevation_deg),
                                  self.max_range_m)

    def scan(self, pose: Any) -> dict[str, float | None]:
        """The exact range at the centre of every sector from ``pose``."""
        return {name: self.true_range(pose, s.azimuth_deg, s.elevation_deg)
                for name, s in self.config.sectors.items() if name in SECTOR_NAMES}

    def reading_at(self, t: float, pose: Any) -> Reading | None:
        """The reading taken at time ``t`` from ``pose`` (with noise, dropouts and faults), or None."""
        out = self._make(np.array([t]), pose_of(pose))
        return out[0] if out else None

    # -- LidarDriver ------------------------------------------------------------------------------

    async def readings(self) -> AsyncIterator[Reading]:
        # Readings start when someone reads, as a port's do when it is opened: the time since this
        # driver was made is not replayed in one burst.
        self._next_t = max(self._next_t, self.clock())
        while not self._closed:
            batch = self._batch()
            for reading in batch:
                yield reading
            await asyncio.sleep(POLL_S)

    async def close(self) -> None:
        self._closed = True
        self.status.connected = False

    def _batch(self) -> list[Reading]:
        now = self.clock()
        if self._disconnected.active(now):
            self._next_t = now
            return []
        if not self.status.connected:
            self.status.connected = True
            log.info("sim_lidar_reconnected")
        dt = 1.0 / self.rate_hz
        n = int((now - self._next_t) / dt) + 1 if now >= self._next_t else 0
        if n <= 0:
            return []
        if n > MAX_BATCH:
            self._next_t = now - (MAX_BATCH - 1) * dt
            n = MAX_BATCH
        times = self._next_t + dt * np.arange(n)
        self._next_t = float(times[-1] + dt)
        if self._stale.active(now):
            return []
        try:
            pose = pose_of(self.pose_source())
        except Exception as exc:  # no pose yet (telemetry not arrived): nothing to measure from
            self.status.count_error("no_pose", n)
            log.debug("sim_lidar_no_pose", error=str(exc))
            return []
        return self._make(times, pose, stamp=now)

    def _make(self, times: np.ndarray, pose: Pose, stamp: float | None = None) -> list[Reading]:
        """Readings pointed as the schedule was at ``times``, ranged from ``pose``; each is stamped
        ``stamp`` (default: its own time), when it is handed over, as hardware drivers stamp receipt:
        a batch is ranged from the pose of its hand-over, so that is the instant it describes."""
        dirs = [self.schedule.at(float(t)) for t in times]
        az = np.array([d.azimuth_deg for d in dirs])
        el = np.array([d.elevation_deg for d in dirs])
        rays = ray_directions(pose, az, el)
        origins = np.broadcast_to(np.array([pose.e_m, pose.n_m, pose.alt_rel_m]), rays.shape)
        ranges = self.world.raycast_many(origins, rays, self.max_range_m)
        out: list[Reading] = []
        garbage = self._garbage.active(float(times[-1]))
        for t, d, r in zip(times, dirs, ranges, strict=True):
            t = float(t)
            if self.dropout_p and self._rng.random() < self.dropout_p:
                self.status.count_error("dropout")
                continue
            if garbage and self._rng.random() < self._garbage_ratio:
                self.status.count_error("checksum")
                continue
            rng: float | None = None if math.isnan(r) else float(r)
            spiked = self._spike_for(d.name)
            if spiked is not None:
                rng = spiked
            elif rng is not None and self.noise_m:
                rng = max(0.0, rng + self._rng.gauss(0.0, self.noise_m))
                if rng > self.max_range_m:
                    rng = None
            signal = 0.0 if rng is None else max(0.05, 1.0 - rng / self.max_range_m)
            self.status.count_reading(t)
            out.append(Reading(t if stamp is None else stamp, d.azimuth_deg, d.elevation_deg, rng, signal, d.aim_deg))
        return out

    def _spike_for(self, sector: str) -> float | None:
        for i, (range_m, only) in enumerate(self._spikes):
            if only is None or only == sector:
                del self._spikes[i]
                return range_m
        return None


def static_world_driver(config: LidarConfig, *, pose: Any = None, pose_source: Callable[[], Any] | None = None,
                        world: Any = None, **extra: Any) -> SimLidar:
    """A SimLidar over ``config.world`` (a scenario file) seen from a fixed ``pose`` (default: above
    Home at the scenario's cruise altitude, facing the first target point) or from ``pose_source``."""
    scenario = None
    if world is None:
        from pathguard.sim.world import World

        if config.world:
            from pathguard.sim.scenario import load_scenario

            scenario = load_scenario(Path(config.world))
            world = scenario.make_world()
        else:
            world = World()
    if pose_source is None:
        if pose is None:
            alt = scenario.mission.cruise_alt_m if scenario is not None else 50.0
            heading = scenario.initial_heading_deg() if scenario is not None else 0.0
            pose = Pose(0.0, 0.0, alt, 0.0, 0.0, heading)
        fixed = pose_of(pose)
        pose_source = lambda: fixed  # noqa: E731
    return SimLidar(world, pose_source, config, **extra)
