"""The motorized pointer: which of the five directions a single rangefinder faces at a time.

The paper turns one LIDAR through head, up, down, left and right; this schedule gives each
reading its direction from the time it was taken. Head is visited twice per cycle because it
alone decides whether to act (Table 1: head clear means proceed).

Head's visits can fan out (``fan_deg``): the nose, then that far left, the nose, that far right. A
single return says nothing of an obstacle's size or of which side of the beam it lies; returns
either side of the nose tell where its bulk is, and see what stands beside the track that the
nose's ray passes (at 38 m, 12 degrees is 8 m to the side).

The pointer can turn its whole pattern by an aim angle (``aim``): in a crosswind the nose points
asin(wind / airspeed) off the track, and a head beam on the nose looks beside where the aircraft
goes (30 degrees at 5 m/s on a 10 m/s wing, three times the head window). Aimed along the ground
track, head sees what the aircraft will reach. Each direction carries the aim it was taken with,
so a reading is binned into its sector by its place in the pattern and ranged along its true ray.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

DEFAULT_ORDER = ("head", "left", "head", "right", "head", "up", "head", "down")
FAN = (0.0, -1.0, 0.0, 1.0)  # head's successive visits, in fan_deg: the nose between each side


@dataclass(frozen=True)
class Direction:
    name: str
    azimuth_deg: float  # body frame, the aim included
    elevation_deg: float
    aim_deg: float = 0.0  # how far the pattern was turned from the nose (clockwise)


class PointingSchedule:
    """Cycles through ``order`` spending ``dwell_s`` on each direction, from time ``t0``."""

    def __init__(self, sectors: Mapping[str, object], dwell_s: float,
                 order: Sequence[str] = DEFAULT_ORDER, t0: float = 0.0, aim_limit_deg: float = 0.0,
                 fan_deg: float = 0.0) -> None:
        if dwell_s <= 0:
            raise ValueError(f"dwell_s must be > 0, got {dwell_s}")
        unknown = [name for name in order if name not in sectors]
        if unknown:
            raise ValueError(f"pointing order names unknown sectors: {unknown}")
        heads = itertools.count()
        self.directions = tuple(
            Direction(n, float(sectors[n].azimuth_deg)
                      + (fan_deg * FAN[next(heads) % len(FAN)] if n == "head" else 0.0),
                      float(sectors[n].elevation_deg))
            for n in order)
        self.dwell_s = dwell_s
        self.t0 = t0
        self.aim_limit_deg = abs(float(aim_limit_deg))  # the pointer's travel each side of the nose
        self.aim_deg = 0.0
        self._aimed = self.directions

    def aim(self, offset_deg: float) -> float:
        """Turn the pattern ``offset_deg`` clockwise from the nose (held to the pointer's travel);
        returns the aim taken."""
        limit = self.aim_limit_deg
        aim = max(-limit, min(limit, float(offset_deg))) if offset_deg == offset_deg else 0.0
        if aim != self.aim_deg:
            self.aim_deg = aim
            self._aimed = tuple(Direction(d.name, d.azimuth_deg + aim, d.elevation_deg, aim) for d in self.directions)
        return aim

    @property
    def cycle_s(self) -> float:
        return self.dwell_s * len(self.directions)

    def at(self, t: float) -> Direction:
        """The direction the sensor faced at time ``t``."""
        slot = int((t - self.t0) // self.dwell_s) % len(self.directions)
        return self._aimed[slot]
