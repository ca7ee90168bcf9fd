"""Known obstacles as circles in the local frame, and the shortest detours around them.

An edge whose straight line enters a circle costs its shortest way round: tangent lines and the
arc between them. The arc is flown as edges of a polygon circumscribed about the circle
(``ARC_VERTICES`` corners, set a hair outside), so every leg of the detour stays outside every
circle and the detour can be uploaded as waypoints. Shortest ways round several (even
overlapping) circles come from a visibility graph over all polygon corners: Floyd-Warshall
between corners, then the best first and last corner for each blocked pair of points.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

ARC_VERTICES = 24  # polygon corners per circle: the detour is at most ~1 % longer than the true arc
CLEARANCE = 1e-6  # corners sit this fraction beyond the circumscribed radius, so legs never touch
ROWS_PER_CHUNK = 128  # rows of pair tests per numpy batch: bounds memory at n = 1000
CHUNK_ELEMENTS = 2_000_000  # floats per temporary array in the detour search


@dataclass(frozen=True)
class Obstacle:
    """A circle to stay out of: centre (east, north) and radius in metres, safety margin included."""

    x_m: float
    y_m: float
    radius_m: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.x_m, self.y_m, self.radius_m)):
            raise ValueError(f"obstacle must be finite, found {self}")
        if self.radius_m <= 0.0:
            raise ValueError(f"obstacle radius must be positive, found {self.radius_m} m")


def as_obstacles(obstacles: Iterable[Obstacle | tuple[float, float, float]]) -> tuple[Obstacle, ...]:
    """Obstacles from Obstacle objects or (x_m, y_m, radius_m) tuples; ValueError names a bad one."""
    out = []
    for i, item in enumerate(obstacles):
        if isinstance(item, Obstacle):
            out.append(item)
            continue
        try:
            x, y, r = (float(v) for v in item)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise ValueError(f"obstacle {i} must be an Obstacle or (x_m, y_m, radius_m), found {item!r}") from None
        out.append(Obstacle(x, y, r))
    return tuple(out)


def segments_clear(p: np.ndarray, q: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """For segments p[i]-q[i] (any leading shape), whether each stays out of every circle."""
    d = q - p
    length2 = np.maximum(np.einsum("...k,...k->...", d, d), 1e-300)
    clear = np.ones(d.shape[:-1], dtype=bool)
    for c, r in zip(centres, radii, strict=True):
        w = c - p
        t = np.clip(np.einsum("...k,...k->...", w, d) / length2, 0.0, 1.0)
        gap = p + t[..., None] * d - c
        clear &= np.einsum("...k,...k->...", gap, gap) >= r * r
    return clear


@functools.lru_cache(maxsize=4)  # a few situations back; each is v^2 floats (v = 24 per obstacle)
def _corner_graph(obstacles: tuple[Obstacle, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Polygon corners round ``obstacles`` and the shortest corner-to-corner distances (and the
    visible edges they are made of). Cached: a reroute asks for the same obstacles several times,
    and the obstacle map changes far less often than that. The arrays are read-only."""
    centres = np.array([[o.x_m, o.y_m] for o in obstacles], dtype=float).reshape(-1, 2)
    radii = np.array([o.radius_m for o in obstacles], dtype=float)
    k = ARC_VERTICES
    angles = 2.0 * np.pi * np.arange(k) / k
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    outer = radii / math.cos(math.pi / k) * (1.0 + CLEARANCE)
    corners = (centres[:, None, :] + outer[:, None, None] * ring[None, :, :]).reshape(-1, 2)
    # Corners inside another circle (overlapping obstacles) cannot be flown to.
    inside = np.zeros(len(corners), dtype=bool)
    for c, r in zip(centres, radii, strict=True):
        inside |= np.sum((corners - c) ** 2, axis=1) < r * r
    corners = corners[~inside]
    v = len(corners)
    dist = edge = np.zeros((0, 0))
    if v:
        seen = segments_clear(corners[:, None, :], corners[None, :, :], centres, radii)
        edge = np.sqrt(np.sum((corners[:, None, :] - corners[None, :, :]) ** 2, axis=2))
        edge = np.where(seen, edge, np.inf)
        np.fill_diagonal(edge, np.inf)
        dist = edge.copy()
        np.fill_diagonal(dist, 0.0)
        through = np.empty_like(dist)
        for m in range(v):  # Floyd-Warshall in place (the NN reroute runs on the event loop: keep it lean)
            np.add(dist[:, m:m + 1], dist[m:m + 1, :], out=through)
            np.minimum(dist, through, out=dist)
    for array in (corners, dist, edge):
        array.flags.writeable = False
    return corners, dist, edge


class DetourGraph:
    """Shortest obstacle-free ways between points, for one set of obstacles."""

    def __init__(self, obstacles: tuple[Obstacle, ...]) -> None:
        self.obstacles = obstacles
        self.centres = np.array([[o.x_m, o.y_m] for o in obstacles], dtype=float).reshape(-1, 2)
        self.radii = np.array([o.radius_m for o in obstacles], dtype=float)
        self.corners, self.corner_dist, self._edge = _corner_graph(tuple(obstacles))

    def check_points(self, xy: np.ndarray) -> None:
        for j, (c, r) in enumerate(zip(self.centres, self.radii, strict=True)):
            inside = np.flatnonzero(np.sum((xy - c) ** 2, axis=1) < r * r)
            if inside.size:
                i = int(inside[0])
                raise ValueError(f"point {i} at ({xy[i, 0]:.1f}, {xy[i, 1]:.1f}) m lies inside obstacle {j} "
                                 f"{self.obstacles[j]}")

    def cost_matrix(self, xy: np.ndarray) -> np.ndarray:
        """Pairwise flown lengths: straight where clear, else the shortest detour."""
        self.check_points(xy)
        n = len(xy)
        direct = np.sqrt(np.sum((xy[:, None, :] - xy[None, :, :]) ** 2, axis=2))
        clear = np.empty((n, n), dtype=bool)
        for lo in range(0, n, ROWS_PER_CHUNK):
            hi = min(n, lo + ROWS_PER_CHUNK)
            clear[lo:hi] = segments_clear(xy[lo:hi, None, :], xy[None, :, :], self.centres, self.radii)
        clear |= clear.T  # the same segment both ways; guards against rounding asymmetry
        cost = direct.copy()
        bi, bj = np.nonzero(~clear & np.triu(np.ones((n, n), dtype=bool), 1))
        self._xy = xy
        if bi.size == 0:
            return cost
        v = len(self.corners)
        if v == 0:
            raise ValueError("obstacles overlap so that no way round them exists")
        # point -> corner legs that are clear
        reach = np.sqrt(np.sum((xy[:, None, :] - self.corners[None, :, :]) ** 2, axis=2))
        reach = np.where(segments_clear(xy[:, None, :], self.corners[None, :, :], self.centres, self.radii),
                         reach, np.inf)
        # best corner path from point i to each corner w: first leg to a corner u, then the corner graph
        to_corner = np.empty((n, v))
        self._first = np.empty((n, v), dtype=int)
        rows = max(1, CHUNK_ELEMENTS // (v * v))
        for lo in range(0, n, rows):
            via = reach[lo:lo + rows, :, None] + self.corner_dist[None, :, :]  # (rows, u, w)
            self._first[lo:lo + rows] = via.argmin(axis=1)
            to_corner[lo:lo + rows] = via.min(axis=1)
        best = np.empty(bi.size)
        pairs = max(1, CHUNK_ELEMENTS // v)
        for lo in range(0, bi.size, pairs):
            best[lo:lo + pairs] = (to_corner[bi[lo:lo + pairs]] + reach[bj[lo:lo + pairs]]).min(axis=1)
        if not np.isfinite(best).all():
            k = int(np.flatnonzero(~np.isfinite(best))[0])
            raise ValueError(f"point {int(bj[k])} cannot be reached from point {int(bi[k])}: "
                             "obstacles close the way")
        cost[bi, bj] = best
        cost[bj, bi] = best
        self._to_corner, self._reach = to_corner, reach
        self._blocked = {(int(a), int(b)) for a, b in zip(bi, bj, strict=True)}
        return cost

    def detour(self, i: int, j: int) -> np.ndarray:
        """Corner points flown between points i and j (empty when the straight leg is clear)."""
        a, b, flip = (i, j, False) if i < j else (j, i, True)
        if (a, b) not in getattr(self, "_blocked", set()):
            return np.zeros((0, 2))
        last = int((self._to_corner[a] + self._reach[b]).argmin())
        u = int(self._first[a, last])
        path = [u]
        for _ in range(len(self.corners)):  # the next hop on a shortest path: an edge, then the rest
            if path[-1] == last:
                break
            path.append(int((self._edge[path[-1]] + self.corner_dist[:, last]).argmin()))
        pts = self.corners[path]
        return pts[::-1] if flip else pts
