"""The ``Sweep``: an immutable snapshot of the five directions, replaced (never mutated) on each
update so the decision task can read it at any time without locks or queues."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

# Table 1's bit order (left, right, up, down, head), as in [avoidance.table] keys.
TABLE_ORDER = ("left", "right", "up", "down", "head")


class Ray(NamedTuple):
    """A sector's latest return in one part of its window: -1 left of its centre, 0 the centre, 1 right
    (a pointer's fan, or a scanner's sweep through the window); ``range_m`` None: nothing met."""

    part: int
    azimuth_deg: float  # body frame
    range_m: float | None


@dataclass(frozen=True, slots=True)
class SectorState:
    """One direction as of the snapshot time.

    ``range_m`` is the latest valid reading (``None``: no return, i.e. clear); ``age_s`` how old
    that reading is (``inf`` if there was none); ``valid`` whether it is younger than
    ``stale_ms`` (an invalid direction is unhealthy: its ``blocked`` bit is the last decided
    value, not a fresh one); ``ground`` whether the latest reading was taken for the ground;
    ``azimuth_deg`` the body-frame azimuth that reading was taken at (a pointer aimed along the
    track turns it off the sector's centre; None: the centre); ``rays`` the latest return in each part
    of the window, fresh ones only, left to right (the ground's taken for nothing met).
    """

    name: str
    range_m: float | None
    age_s: float
    valid: bool
    blocked: bool
    ground: bool = False
    azimuth_deg: float | None = None
    rays: tuple[Ray, ...] = ()

    @property
    def healthy(self) -> bool:
        return self.valid


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """Sensor-level health, published for the daemon's failsafe decision."""

    connected: bool
    healthy: bool
    readings_per_s: float
    error_ratio: float
    errors: Mapping[str, int]
    dropped: int
    unhealthy_sectors: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Sweep:
    """``seq`` grows by one per snapshot; ``t`` is when it was made; ``reading_t`` the
    ``t_monotonic`` of the reading that caused it (``None`` for a health/timer update), so
    ``t - reading_t`` is the reader's share of the sensing latency."""

    seq: int
    t: float
    reading_t: float | None
    sectors: Mapping[str, SectorState]
    health: SensorHealth

    def __getitem__(self, name: str) -> SectorState:
        return self.sectors[name]

    @property
    def healthy(self) -> bool:
        return self.health.healthy and not self.health.unhealthy_sectors

    @property
    def blocked(self) -> dict[str, bool]:
        return {name: s.blocked for name, s in self.sectors.items()}

    @property
    def bits(self) -> str:
        """Table 1's five bits, left right up down head, '1' = blocked."""
        return "".join("1" if self.sectors[n].blocked else "0" for n in TABLE_ORDER if n in self.sectors)

    def as_dict(self) -> dict[str, object]:
        return {
            "seq": self.seq, "t": self.t, "reading_t": self.reading_t, "bits": self.bits,
            "healthy": self.healthy,
            "sectors": {n: {"range_m": s.range_m,
                            "age_s": s.age_s if s.age_s != float("inf") else None, "valid": s.valid,
                            "blocked": s.blocked, "ground": s.ground} for n, s in self.sectors.items()},
            "health": {"connected": self.health.connected, "healthy": self.health.healthy,
                       "readings_per_s": self.health.readings_per_s,
                       "error_ratio": self.health.error_ratio, "errors": dict(self.health.errors),
                       "dropped": self.health.dropped,
                       "unhealthy_sectors": list(self.health.unhealthy_sectors)},
        }
