"""The simulated LIDAR's pose from autopilot telemetry, carried forward to the moment it is asked for.

Against an external autopilot (ArduPlane SITL, or the built-in one in its own process) the sensor
has no simulator truth to read: it takes the pose the link reports (``VehicleState``). Telemetry
arrives tens of times a second and a little late, the rangefinder reads hundreds of times a
second, and the aircraft keeps flying in between: each pose is the last position sample moved
on from that sample's time to now, at constant turn rate, ground speed and climb rate (a 45°
bank turns a 10 m/s aircraft ~55°/s, so a straight-line guess would swing the beams off).

Times are the link's wall clock (``VehicleState.t_monotonic``); ``speedup`` is how many autopilot
seconds pass per wall second (1 for SITL in real time; a callable measuring it for `pathguard run`,
which is not told), used to turn the autopilot's ground speed
into metres per wall second and to bound how far a pose may be carried. Without a valid position
and Home there is no pose: ``LookupError``, which the SimLidar counts and measures nothing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pathguard.sim.lidar import Pose

POSE_STREAM_HZ = 25.0  # position/attitude rate the pose needs: a 25 m/s aircraft moves 1 m between samples
MAX_CARRY_S = 1.0  # autopilot seconds a pose is carried past its sample at most (then held)
STALE_S = 3.0  # autopilot seconds without a new position sample: no pose (the sensor is lost)
MIN_CHORD_M = 0.3  # shorter moves between samples say nothing about the course: use the heading
MAX_TURN_DEG_S = 120.0  # turn rates beyond this are noise between samples, not flight


@dataclass(frozen=True)
class PoseSample:
    """One position sample from telemetry, in the link's wall clock."""

    t_s: float
    e_m: float
    n_m: float
    alt_rel_m: float
    roll_deg: float
    pitch_deg: float
    heading_deg: float
    groundspeed_m_s: float


def sample_of(state: Any) -> PoseSample | None:
    """The position sample in a ``VehicleState`` (None without a valid position in the Home frame)."""
    if state is None or getattr(state, "home", None) is None:
        return None
    e, n, alt = float(state.e_m), float(state.n_m), float(state.alt_rel_m)
    if not (math.isfinite(e) and math.isfinite(n) and math.isfinite(alt)):
        return None
    age = float(state.position_age_s)
    t = float(state.t_monotonic) - (age if math.isfinite(age) else 0.0)
    yaw = float(state.yaw_deg)
    heading = yaw % 360.0 if math.isfinite(yaw) else float(state.heading_deg)  # VFR_HUD heading is whole degrees
    return PoseSample(t, e, n, alt, _finite(state.roll_deg), _finite(state.pitch_deg), _finite(heading),
                      _finite(state.groundspeed_m_s))


def _finite(x: Any, default: float = 0.0) -> float:
    x = float(x)
    return x if math.isfinite(x) else default


def _wrap_deg(d: float) -> float:
    return (d + 180.0) % 360.0 - 180.0


class TelemetryPose:
    """``pose_source`` for ``SimLidar``: ``TelemetryPose(lambda: vehicle.state)``; ``pose()`` is now.

    ``update(state)`` takes a ``VehicleState`` (called by ``pose()`` itself when ``state_source``
    is given); ``pose_at(t_s)`` is the pose at wall time ``t_s``.
    """

    def __init__(self, state_source: Callable[[], Any] | None = None, *,
                 speedup: float | Callable[[], float] = 1.0, clock: Callable[[], float] = time.monotonic) -> None:
        if not callable(speedup) and speedup <= 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.state_source = state_source
        # A number, or a callable measuring it (`pathguard run` does not know how fast its autopilot runs).
        self._speedup = speedup
        self.clock = clock
        self.last: PoseSample | None = None
        self.previous: PoseSample | None = None

    def update(self, state: Any) -> None:
        sample = sample_of(state)
        if sample is None:
            return
        last = self.last
        if last is not None and sample.t_s <= last.t_s + 1e-9:
            if sample.t_s >= last.t_s - 1e-9:
                self.last = sample  # same position sample, newer attitude
            return
        self.previous, self.last = last, sample

    @property
    def speedup(self) -> float:
        return float(self._speedup()) if callable(self._speedup) else float(self._speedup)

    def __call__(self) -> Pose:
        return self.pose()

    def pose(self) -> Pose:
        if self.state_source is not None:
            self.update(self.state_source())
        return self.pose_at(self.clock())

    def pose_at(self, t_s: float) -> Pose:
        s = self.last
        if s is None:
            raise LookupError("no position and Home from the autopilot yet")
        age_s, k = t_s - s.t_s, self.speedup
        if age_s * k > STALE_S:
            raise LookupError(f"no position from the autopilot for {age_s * k:.1f} s")
        dt = min(max(0.0, age_s), MAX_CARRY_S / k)
        course, turn, climb = self._rates(k)
        speed = s.groundspeed_m_s * k
        yaw_change = turn * dt
        if abs(yaw_change) < 1e-6:
            de = speed * dt * math.sin(course)
            dn = speed * dt * math.cos(course)
        else:
            radius = speed / turn
            de = radius * (math.cos(course) - math.cos(course + yaw_change))
            dn = radius * (math.sin(course + yaw_change) - math.sin(course))
        return Pose(s.e_m + de, s.n_m + dn, s.alt_rel_m + climb * dt, s.roll_deg, s.pitch_deg,
                    (s.heading_deg + math.degrees(yaw_change)) % 360.0)

    def _rates(self, k: float) -> tuple[float, float, float]:
        """Course at the last sample (rad, clockwise from north), turn rate (rad per wall s), climb (m per wall s)."""
        s, p = self.last, self.previous
        assert s is not None
        if p is None or s.t_s - p.t_s <= 1e-6 or (s.t_s - p.t_s) * k > STALE_S:
            return math.radians(s.heading_deg), 0.0, 0.0
        dt = s.t_s - p.t_s
        turn = math.radians(_wrap_deg(s.heading_deg - p.heading_deg)) / dt
        limit = math.radians(MAX_TURN_DEG_S) * k
        turn = max(-limit, min(limit, turn))
        climb = (s.alt_rel_m - p.alt_rel_m) / dt
        de, dn = s.e_m - p.e_m, s.n_m - p.n_m
        if math.hypot(de, dn) < MIN_CHORD_M:
            return math.radians(s.heading_deg), turn, climb
        # The chord between two samples of a turn points along the course half way between them.
        return math.atan2(de, dn) + turn * dt / 2.0, turn, climb
