"""Obstacles in the local ENU frame (metres around Home, z = altitude above Home), with exact
ray casting for the simulated LIDAR and signed clearance for collision accounting.

Shapes: vertical cylinders (centre, radius, base and top altitude), boxes (centre, east/north
size, base and top, rotated by ``yaw_deg`` clockwise from north) and spheres. Optionally flat
ground at z = 0. Every query is closed-form (no sampling) and vectorized over rays.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

_EPS = 1e-12


@dataclass(frozen=True)
class Cylinder:
    e_m: float
    n_m: float
    radius_m: float
    base_m: float
    top_m: float
    name: str = ""


@dataclass(frozen=True)
class Box:
    e_m: float
    n_m: float
    size_e_m: float
    size_n_m: float
    base_m: float
    top_m: float
    yaw_deg: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class Sphere:
    e_m: float
    n_m: float
    alt_m: float
    radius_m: float
    name: str = ""


Obstacle = Cylinder | Box | Sphere


class World:
    """A static set of obstacles. ``raycast`` returns the first hit distance or None."""

    def __init__(self, obstacles: Iterable[Obstacle] = (), *, ground: bool = False) -> None:
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        self.ground = ground
        cyl = [o for o in self.obstacles if isinstance(o, Cylinder)]
        box = [o for o in self.obstacles if isinstance(o, Box)]
        sph = [o for o in self.obstacles if isinstance(o, Sphere)]
        self._cyl = np.array([[o.e_m, o.n_m, o.radius_m, o.base_m, o.top_m] for o in cyl], float).reshape(-1, 5)
        self._box = np.array([[o.e_m, o.n_m, o.size_e_m / 2, o.size_n_m / 2, o.base_m, o.top_m,
                               math.radians(o.yaw_deg)] for o in box], float).reshape(-1, 7)
        self._sph = np.array([[o.e_m, o.n_m, o.alt_m, o.radius_m] for o in sph], float).reshape(-1, 4)
        # Each kind present: its shapes, their (e, n, horizontal bounding radius) to leave out those no ray of a
        # batch can reach, and its ray cast.
        b = self._box
        kinds = ((self._cyl, self._cyl[:, [0, 1, 2]], _cylinders),
                 (b, np.column_stack([b[:, 0], b[:, 1], np.hypot(b[:, 2], b[:, 3])]), _boxes),
                 (self._sph, self._sph[:, [0, 1, 3]], _spheres))
        self._kinds = [k for k in kinds if len(k[0])]

    @staticmethod
    def _within(reach: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_range_m: float) -> np.ndarray:
        """Shapes whose bounding circle lies within ``max_range_m`` of the origins' east-north box."""
        gap = np.maximum(np.maximum(lo - reach[:, :2], reach[:, :2] - hi), 0.0)
        return np.hypot(gap[:, 0], gap[:, 1]) - reach[:, 2] <= max_range_m

    def raycast(self, origin_xyz: Sequence[float], direction_xyz: Sequence[float],
                max_range_m: float) -> float | None:
        """Distance along the ray to the first obstacle surface within ``max_range_m``, else None."""
        d = self.raycast_many(np.asarray(origin_xyz, float)[None, :], np.asarray(direction_xyz, float)[None, :],
                              max_range_m)[0]
        return None if math.isnan(d) else float(d)

    def raycast_many(self, origins: np.ndarray, directions: np.ndarray, max_range_m: float) -> np.ndarray:
        """(N,) hit distances (NaN: no hit within range) for (N,3) origins and directions."""
        o = np.atleast_2d(np.asarray(origins, float))
        d = np.atleast_2d(np.asarray(directions, float))
        o, d = np.broadcast_arrays(o, d)
        norm = np.linalg.norm(d, axis=1)
        d = d / np.where(norm > 0, norm, 1.0)[:, None]
        best = np.full(len(o), np.inf)
        if self._kinds:
            # A batch of the simulated LIDAR's rays shares one origin: most shapes are out of its reach.
            lo, hi = o[:, :2].min(axis=0), o[:, :2].max(axis=0)
            for shapes, reach, cast in self._kinds:
                near = shapes[self._within(reach, lo, hi, max_range_m)]
                if len(near):
                    best = np.minimum(best, cast(o, d, near).min(axis=1))
        if self.ground:
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(d[:, 2] < -_EPS, -o[:, 2] / d[:, 2], np.inf)
            best = np.minimum(best, np.where(t >= 0, t, np.inf))
        return np.where(best <= max_range_m, best, np.nan)

    def clearance(self, xyz: Sequence[float]) -> float:
        """Signed distance to the nearest obstacle surface (<= 0: inside, a collision)."""
        return float(self.clearance_many(np.asarray(xyz, float)[None, :])[0])

    def clearance_many(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(np.asarray(points, float))
        best = np.full(len(p), np.inf)
        if len(self._cyl):
            c = self._cyl
            dr = np.hypot(p[:, None, 0] - c[:, 0], p[:, None, 1] - c[:, 1]) - c[:, 2]
            dz = np.maximum(c[:, 3] - p[:, None, 2], p[:, None, 2] - c[:, 4])
            best = np.minimum(best, _sdf2(dr, dz).min(axis=1))
        if len(self._box):
            b = self._box
            le, ln = _to_box_frame(p[:, None, 0] - b[:, 0], p[:, None, 1] - b[:, 1], b[:, 6])
            qe, qn = np.abs(le) - b[:, 2], np.abs(ln) - b[:, 3]
            qz = np.maximum(b[:, 4] - p[:, None, 2], p[:, None, 2] - b[:, 5])
            outside = np.sqrt(np.maximum(qe, 0) ** 2 + np.maximum(qn, 0) ** 2 + np.maximum(qz, 0) ** 2)
            inside = np.minimum(np.maximum(np.maximum(qe, qn), qz), 0.0)
            best = np.minimum(best, (outside + inside).min(axis=1))
        if len(self._sph):
            s = self._sph
            dist = np.linalg.norm(p[:, None, :] - s[:, :3], axis=2) - s[:, 3]
            best = np.minimum(best, dist.min(axis=1))
        if self.ground:
            best = np.minimum(best, p[:, 2])
        return best


def _sdf2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    outside = np.hypot(np.maximum(a, 0), np.maximum(b, 0))
    return outside + np.minimum(np.maximum(a, b), 0.0)


def _to_box_frame(de: np.ndarray, dn: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotate east/north offsets into the box's axes (its 'east' axis turned by yaw clockwise)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return de * c - dn * s, de * s + dn * c


def _slab(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry/exit parameters of rays through lo <= o + t·d <= hi (one axis)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (lo - o) * inv, (hi - o) * inv
    parallel = np.abs(d) < _EPS
    inside = (o >= lo) & (o <= hi)
    tmin = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    tmax = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return tmin, tmax


def _first_hit(tmin: np.ndarray, tmax: np.ndarray) -> np.ndarray:
    """Nearest non-negative surface crossing of [tmin, tmax]; a ray starting inside hits at 0."""
    hit = (tmax >= tmin) & (tmax >= 0)
    return np.where(hit, np.maximum(tmin, 0.0), np.inf)


def _cylinders(o: np.ndarray, d: np.ndarray, c: np.ndarray) -> np.ndarray:
    ox, oy, oz = o[:, None, 0] - c[:, 0], o[:, None, 1] - c[:, 1], o[:, None, 2]
    dx, dy, dz = d[:, None, 0], d[:, None, 1], d[:, None, 2]
    a = dx * dx + dy * dy
    b = 2 * (ox * dx + oy * dy)
    cc = ox * ox + oy * oy - c[:, 2] ** 2
    disc = b * b - 4 * a * cc
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        t1 = np.where(a > _EPS, (-b - sq) / (2 * a), np.where(cc <= 0, -np.inf, np.inf))
        t2 = np.where(a > _EPS, (-b + sq) / (2 * a), np.where(cc <= 0, np.inf, -np.inf))
    miss = (a > _EPS) & (disc < 0)
    t1 = np.where(miss, np.inf, t1)
    t2 = np.where(miss, -np.inf, t2)
    zmin, zmax = _slab(oz, dz, c[:, 3], c[:, 4])
    return _first_hit(np.maximum(t1, zmin), np.minimum(t2, zmax))


def _boxes(o: np.ndarray, d: np.ndarray, b: np.ndarray) -> np.ndarray:
    le, ln = _to_box_frame(o[:, None, 0] - b[:, 0], o[:, None, 1] - b[:, 1], b[:, 6])
    de, dn = _to_box_frame(d[:, None, 0] + 0 * b[:, 0], d[:, None, 1] + 0 * b[:, 1], b[:, 6])
    emin, emax = _slab(le, de, -b[:, 2], b[:, 2])
    nmin, nmax = _slab(ln, dn, -b[:, 3], b[:, 3])
    zmin, zmax = _slab(o[:, None, 2] + 0 * b[:, 0], d[:, None, 2] + 0 * b[:, 0], b[:, 4], b[:, 5])
    return _first_hit(np.maximum(np.maximum(emin, nmin), zmin), np.minimum(np.minimum(emax, nmax), zmax))


def _spheres(o: np.ndarray, d: np.ndarray, s: np.ndarray) -> np.ndarray:
    oc = o[:, None, :] - s[:, :3]
    b = np.einsum("nkj,nj->nk", oc, d)
    cc = np.einsum("nkj,nkj->nk", oc, oc) - s[:, 3] ** 2
    disc = b * b - cc
    sq = np.sqrt(np.maximum(disc, 0.0))
    t1, t2 = -b - sq, -b + sq
    t1 = np.where(disc < 0, np.inf, t1)
    t2 = np.where(disc < 0, -np.inf, t2)
    return _first_hit(t1, t2)
