"""The obstacle map: where the rangefinder's hits say obstacles stand, in the local ENU frame.

A hit is localized from the vehicle pose, the sector's body-frame direction and the range.
Hits close to a known obstacle merge into it; an obstacle is a vertical cylinder (circle in
plan) because planning happens in the horizontal plane. The sensor sees only the near surface,
so a fresh obstacle is assumed ``nominal_radius_m`` deep behind it; more hits widen it, up to
``max_radius_m``: past that a hit starts a neighbour, so a wall becomes a chain of circles along
its face, not one circle at its first hit (nor one huge circle swallowing the TPs beside it).

Conservative in height: a hit at altitude h says the obstacle stands from the ground to at least
h + ``vertical_margin_m``; only a return from above (the down beam on a roof) tells its top.
Obstacles not seen again for ``ttl_s`` are forgotten.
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
    def __init__(self, *, nominal_radius_m: float = 10.0, merge_m: float = 15.0, ttl_s: float = 120.0,
                 max_radius_m: float | None = None, vertical_margin_m: float = 10.0) -> None:
        self.nominal_radius_m = nominal_radius_m
        self.merge_m = merge_m
        self.ttl_s = ttl_s
        self.max_radius_m = max_radius_m if max_radius_m is not None else 2.0 * nominal_radius_m
        self.vertical_margin_m = vertical_margin_m
        self._obstacles: dict[int, Obstacle] = {}
        self._next_id = 1

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(self._obstacles.values())

    def add_hit(self, position_enu, direction_enu, range_m: float, t_s: float, *,
                from_above: bool = False) -> tuple[Obstacle, bool]:
        """Record one return; gives the obstacle it belongs to and whether it is new. ``from_above``: the
        return came down onto the obstacle (its top), not off its side."""
        pos = np.asarray(position_enu, dtype=float)
        ray = np.asarray(direction_enu, dtype=float)
        hit = pos + ray * range_m
        horizontal = ray[:2] / max(1e-9, float(np.hypot(*ray[:2])))
        near = sorted((o.surface_distance(hit[0], hit[1]), o.id) for o in self._obstacles.values())
        for distance, oid in near:
            if distance >= self.merge_m:
                break
            obstacle = self._obstacles[oid]
            if distance <= 0.0:  # already inside what is kept out: seen again, its shape stands
                self._refresh(obstacle, hit, t_s, from_above)
                return obstacle, False
            if self._fit(obstacle, hit, horizontal)[1] <= self.max_radius_m:
                self._absorb(obstacle, hit, horizontal, t_s, from_above)
                return obstacle, False
        obstacle = Obstacle(self._next_id, 0.0, 0.0, self.nominal_radius_m, 0.0, float(hit[2]), t_s, t_s)
        self._next_id += 1
        self._absorb(obstacle, hit, horizontal, t_s, from_above)
        self._obstacles[obstacle.id] = obstacle
        return obstacle, True

    def _fit(self, obstacle: Obstacle, hit: np.ndarray | None = None,
             horizontal: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Centre and radius of the obstacle's hits (with one more, if given)."""
        hits = np.array([*obstacle.hits, *([hit[:2]] if hit is not None else [])])
        rays = np.array([*obstacle.rays, *([horizontal] if horizontal is not None else [])])
        ray = rays.mean(axis=0)
        ray /= max(1e-9, float(np.hypot(*ray)))
        # The surface seen faces the sensor: the body lies behind it, along the mean ray.
        centre = hits.mean(axis=0) + ray * self.nominal_radius_m
        spread = float(np.hypot(*(hits - centre).T).max())
        return centre, max(self.nominal_radius_m, spread)

    def _refresh(self, obstacle: Obstacle, hit: np.ndarray, t_s: float, from_above: bool) -> None:
        obstacle.n_hits += 1
        obstacle.last_seen_s = t_s
        obstacle.base_m = 0.0  # what the beam met stands on the ground, as far as anyone can tell
        top = float(hit[2]) if from_above else float(hit[2]) + self.vertical_margin_m
        obstacle.top_m = max(obstacle.top_m, top)

    def _absorb(self, obstacle: Obstacle, hit: np.ndarray, horizontal: np.ndarray, t_s: float,
                from_above: bool = False) -> None:
        obstacle.hits.append(hit[:2].copy())
        obstacle.rays.append(horizontal)
        self._refresh(obstacle, hit, t_s, from_above)
        centre, radius = self._fit(obstacle)
        obstacle.x_m, obstacle.y_m = float(centre[0]), float(centre[1])
        obstacle.radius_m = max(obstacle.radius_m, radius)  # a keep-out never shrinks as hits age out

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
