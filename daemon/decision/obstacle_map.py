"""The obstacle map: where the rangefinder's hits say obstacles stand, in the local ENU frame.

A hit is localized from the vehicle pose, the sector's body-frame direction and the range.
Hits close to a known obstacle merge into it; an obstacle is a vertical cylinder (circle in
plan, altitude band of its hits) because planning happens in the horizontal plane. The sensor
sees only the near surface, so a fresh obstacle is assumed ``nominal_radius_m`` deep behind it;
more hits widen it. Obstacles not seen again for ``ttl_s`` are forgotten.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from pathguard.geodesy import body_to_enu

HITS_KEPT = 64  # per obstacle: enough to shape it, bounded so memory stays flat


def body_direction_enu(azimuth_deg: float, elevation_deg: float, roll_deg: float, pitch_deg: float,
                       yaw_deg: float) -> np.ndarray:
    """Unit ENU vector of a body-frame direction (azimuth clockwise from the nose, elevation up)."""
    return body_to_enu(azimuth_deg, elevation_deg, roll_deg, pitch_deg, yaw_deg)


@dataclass
class Obstacle:
    id: int
    x_m: float
    y_m: float
    radius_m: float
    base_m: float
    top_m: float
    first_seen_s: float
    last_seen_s: float
    hits: deque = field(default_factory=lambda: deque(maxlen=HITS_KEPT), repr=False)
    rays: deque = field(default_factory=lambda: deque(maxlen=HITS_KEPT), repr=False)
    n_hits: int = 0

    def surface_distance(self, x: float, y: float) -> float:
        return math.hypot(x - self.x_m, y - self.y_m) - self.radius_m

    def as_dict(self) -> dict[str, float]:
        return {"id": self.id, "x_m": round(self.x_m, 2), "y_m": round(self.y_m, 2),
                "radius_m": round(self.radius_m, 2), "base_m": round(self.base_m, 1), "top_m": round(self.top_m, 1),
                "hits": self.n_hits}


class ObstacleMap:
    def __init__(self, *, nominal_radius_m: float = 10.0, merge_m: float = 15.0, ttl_s: float = 120.0) -> None:
        self.nominal_radius_m = nominal_radius_m
        self.merge_m = merge_m
        self.ttl_s = ttl_s
        self._obstacles: dict[int, Obstacle] = {}
        self._next_id = 1

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(self._obstacles.values())

    def add_hit(self, position_enu, direction_enu, range_m: float, t_s: float) -> tuple[Obstacle, bool]:
        """Record one return; gives the obstacle it belongs to and whether it is new."""
        pos = np.asarray(position_enu, dtype=float)
        ray = np.asarray(direction_enu, dtype=float)
        hit = pos + ray * range_m
        horizontal = ray[:2] / max(1e-9, float(np.hypot(*ray[:2])))
        for obstacle in self._obstacles.values():
            if obstacle.surface_distance(hit[0], hit[1]) < self.merge_m:
                self._absorb(obstacle, hit, horizontal, t_s)
                return obstacle, False
        obstacle = Obstacle(self._next_id, 0.0, 0.0, self.nominal_radius_m, float(hit[2]), float(hit[2]), t_s, t_s)
        self._next_id += 1
        self._absorb(obstacle, hit, horizontal, t_s)
        self._obstacles[obstacle.id] = obstacle
        return obstacle, True

    def _absorb(self, obstacle: Obstacle, hit: np.ndarray, horizontal: np.ndarray, t_s: float) -> None:
        obstacle.hits.append(hit[:2].copy())
        obstacle.rays.append(horizontal)
        obstacle.n_hits += 1
        obstacle.last_seen_s = t_s
        obstacle.base_m = min(obstacle.base_m, float(hit[2]))
        obstacle.top_m = max(obstacle.top_m, float(hit[2]))
        hits = np.array(obstacle.hits)
        ray = np.mean(np.array(obstacle.rays), axis=0)
        ray /= max(1e-9, float(np.hypot(*ray)))
        # The surface seen faces the sensor: the body lies behind it, along the mean ray.
        centre = hits.mean(axis=0) + ray * self.nominal_radius_m
        spread = float(np.hypot(*(hits - centre).T).max())
        obstacle.x_m, obstacle.y_m = float(centre[0]), float(centre[1])
        obstacle.radius_m = max(self.nominal_radius_m, spread)

    def restore(self, saved: list[dict[str, float]], now_s: float) -> list[Obstacle]:
        """Obstacles from ``as_dict()`` records (a restart in flight), seen last at ``now_s``."""
        out = []
        for d in saved:
            o = Obstacle(int(d["id"]), float(d["x_m"]), float(d["y_m"]), float(d["radius_m"]), float(d["base_m"]),
                         float(d["top_m"]), now_s, now_s, n_hits=int(d.get("hits", 0)))
            self._obstacles[o.id] = o
            self._next_id = max(self._next_id, o.id + 1)
            out.append(o)
        return out

    def expire(self, now_s: float) -> list[Obstacle]:
        """Forget obstacles not seen for ``ttl_s``; gives the ones forgotten."""
        gone = [o for o in self._obstacles.values() if now_s - o.last_seen_s > self.ttl_s]
        for o in gone:
            del self._obstacles[o.id]
        return gone

    def circles(self, safety_radius_m: float) -> list[tuple[float, float, float]]:
        """(x, y, radius + safety) of every obstacle, the form the planner takes."""
        return [(o.x_m, o.y_m, o.radius_m + safety_radius_m) for o in self._obstacles.values()]
