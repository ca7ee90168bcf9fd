"""The flight picture, like the paper's Figure 6: planned route, flown track, obstacles,
temporary TPs and the replanned route, legible at a glance. Beside the map, a zoom on each close
pass by an obstacle (an *encounter*), with the distance flown from its edge written on it: at the
map's scale a 3 m pass and a 30 m pass look the same."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display on a companion board or in CI
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

ENCOUNTER_M = 60.0  # a pass closer than this to an obstacle's edge gets a zoom
ZOOM_MARGIN_M = 40.0  # shown around the closest approach, beyond the distance itself
MAX_ENCOUNTERS = 4  # zooms beyond this would be too small to read
MAP_IN = 8.0  # the main map's size (inches)
DPI = 110


@dataclass(frozen=True)
class Encounter:
    """The flown track's closest pass by one obstacle."""

    distance_m: float  # from the obstacle's edge; negative (or 0) inside it
    track_xy: tuple[float, float]  # the closest point of the track
    edge_xy: tuple[float, float]  # the nearest point of the obstacle's edge
    kind: str  # "circle", "polygon" or "known" (a sensed circle, used with no true obstacles)
    index: int  # in its own list


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` atomically: a reader (or a power loss) never sees half a picture."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format=path.suffix.lstrip(".") or "png")
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide the picture from whoever reviews it
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def _segment_closest(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points ``p`` to segments ``a``-``b`` and the nearest point of each segment
    (all (..., 2), broadcast together)."""
    ab = b - a
    length2 = (ab * ab).sum(axis=-1)
    t = ((p - a) * ab).sum(axis=-1) / np.where(length2 > 0, length2, 1.0)  # a point segment: t = 0
    q = a + np.clip(t, 0.0, 1.0)[..., None] * ab
    return np.linalg.norm(p - q, axis=-1), q


def inside_polygon(p: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Even-odd test of points ``p`` (m, 2) against a polygon's ``corners`` (k, 2)."""
    a, b = corners, np.roll(corners, -1, axis=0)
    px, py = p[:, None, 0], p[:, None, 1]
    crosses = (a[:, 1] > py) != (b[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):  # horizontal edges never cross: masked out
        x_at = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (crosses & (px < x_at)).sum(axis=1) % 2 == 1


def polygon_distance(p: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance from points ``p`` (m, 2) to a polygon's edge (negative inside) and the
    nearest edge point of each (m, 2)."""
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    corners = np.asarray(corners, dtype=float).reshape(-1, 2)
    d, q = _segment_closest(p[:, None, :], corners[None], np.roll(corners, -1, axis=0)[None])
    j = d.argmin(axis=1)
    rows = np.arange(len(p))
    return np.where(inside_polygon(p, corners), -d[rows, j], d[rows, j]), q[rows, j]


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _circle_pass(a: np.ndarray, b: np.ndarray, x: float, y: float, r: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Closest pass of the track segments a-b by a circle: against the polyline, not its samples,
    so a 5 Hz track still measures a pass to the decimetre."""
    c = np.array([x, y])
    d, q = _segment_closest(c, a, b)
    i = int(d.argmin())
    away = q[i] - c
    norm = float(np.hypot(*away))
    edge = c + r * (away / norm if norm > 0 else np.array([1.0, 0.0]))
    return float(d[i] - r), q[i], edge


def _polygon_pass(p: np.ndarray, a: np.ndarray, b: np.ndarray,
                  corners: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Closest pass of the track (vertices p, segments a-b) by a polygon: the track's vertices
    against its edges (negative inside), its corners against the track's segments (a pass by a
    corner between samples), and 0 where a segment cuts an edge."""
    sd, edge = polygon_distance(p, corners)
    i = int(sd.argmin())
    best = (float(sd[i]), p[i], edge[i])
    dc, qc = _segment_closest(corners[:, None, :], a[None], b[None])  # (k, s)
    k, s = np.unravel_index(int(dc.argmin()), dc.shape)
    if dc[k, s] < best[0]:
        best = (float(dc[k, s]), qc[k, s], corners[k])
    if best[0] > 0:
        r, e0 = (b - a)[:, None, :], corners[None]
        q = (np.roll(corners, -1, axis=0) - corners)[None]
        w = e0 - a[:, None, :]
        denom = _cross(r, q)
        with np.errstate(divide="ignore", invalid="ignore"):  # parallel pairs: masked by denom != 0
            t, u = _cross(w, q) / denom, _cross(w, r) / denom
        hit = (denom != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
        if hit.any():
            si, ei = np.argwhere(hit)[0]
            point = a[si] + t[si, ei] * (b[si] - a[si])
            best = (0.0, point, point)
    return best


def find_encounters(track_xy: np.ndarray | None, *, circles: Sequence[tuple[float, float, float]] = (),
                    polygons: Sequence[np.ndarray] = (), known: Sequence[tuple[float, float, float]] = (),
                    within_m: float = ENCOUNTER_M, limit: int = MAX_ENCOUNTERS) -> list[Encounter]:
    """The obstacles the track passes within ``within_m`` of, closest first (at most ``limit``).
    The true obstacles where there are any, else the sensed (known) circles."""
    if track_xy is None:
        return []
    p = np.asarray(track_xy, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if not len(p) or within_m <= 0:
        return []
    a, b = (p[:-1], p[1:]) if len(p) > 1 else (p, p)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    shapes: list[tuple[str, int, np.ndarray]] = [
        ("circle", i, np.asarray(c, dtype=float)) for i, c in enumerate(circles)]
    shapes += [("polygon", i, np.asarray(c, dtype=float).reshape(-1, 2)) for i, c in enumerate(polygons)]
    if not shapes:
        shapes = [("known", i, np.asarray(c, dtype=float)) for i, c in enumerate(known)]
    found: list[Encounter] = []
    for kind, index, shape in shapes:
        if kind == "polygon":
            if len(shape) < 2 or not np.isfinite(shape).all():
                continue
            box_lo, box_hi = shape.min(axis=0), shape.max(axis=0)
        else:
            if len(shape) < 3 or not np.isfinite(shape[:3]).all():
                continue
            box_lo, box_hi = shape[:2] - shape[2], shape[:2] + shape[2]
        # Only the segments near the obstacle: a long flight by a many-cornered one stays cheap.
        near = (hi >= box_lo - within_m).all(axis=1) & (lo <= box_hi + within_m).all(axis=1)
        if not near.any():
            continue
        sa, sb = a[near], b[near]
        if kind == "polygon":
            vertices = np.unique(np.vstack([sa, sb]), axis=0)
            distance, track, edge = _polygon_pass(vertices, sa, sb, shape)
        else:
            distance, track, edge = _circle_pass(sa, sb, *shape[:3])
        if distance <= within_m:
            found.append(Encounter(distance, (float(track[0]), float(track[1])),
                                   (float(edge[0]), float(edge[1])), kind, index))
    found.sort(key=lambda e: e.distance_m)
    return found[:max(limit, 0)]


def _draw_obstacles(ax: Axes, obstacles: Sequence[tuple[float, float, float]], polygons: Sequence[np.ndarray],
                    known: Sequence[tuple[float, float, float]], safety_m: float, *, labels: bool) -> None:
    for i, (x, y, r) in enumerate(obstacles):
        ax.add_patch(Circle((x, y), r, color="tab:red", alpha=0.55, zorder=4,
                            label="obstacle" if labels and i == 0 else None))
        if safety_m > 0:
            ax.add_patch(Circle((x, y), r + safety_m, fill=False, ls=":", color="tab:red", zorder=4,
                                label="safety radius" if labels and i == 0 else None))
    for i, corners in enumerate(polygons):
        ax.add_patch(Polygon(np.asarray(corners), closed=True, color="tab:red", alpha=0.55, zorder=4,
                             label="obstacle" if labels and i == 0 and not obstacles else None))
    ring_known = safety_m > 0 and not obstacles and not polygons  # a real flight: the sensed map is all there is
    for i, (x, y, r) in enumerate(known):
        ax.add_patch(Circle((x, y), r, fill=False, ls="-", lw=1.0, color="darkorange", zorder=4,
                            label="obstacle as sensed" if labels and i == 0 else None))
        if ring_known:
            ax.add_patch(Circle((x, y), r + safety_m, fill=False, ls=":", color="darkorange", zorder=4,
                                label="safety radius" if labels and i == 0 else None))


def _draw_encounter(ax: Axes, number: int, enc: Encounter, *, track: np.ndarray | None,
                    obstacles: Sequence[tuple[float, float, float]], polygons: Sequence[np.ndarray],
                    known: Sequence[tuple[float, float, float]], safety_m: float) -> None:
    half = abs(enc.distance_m) + ZOOM_MARGIN_M
    cx, cy = enc.track_xy
    _draw_obstacles(ax, obstacles, polygons, known, safety_m, labels=False)
    if safety_m > 0 and polygons:
        # A polygon's safety ring is its distance field's contour: exact for any shape.
        gx, gy = np.meshgrid(np.linspace(cx - half, cx + half, 160), np.linspace(cy - half, cy + half, 160))
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        for corners in polygons:
            d, _ = polygon_distance(grid, corners)
            ax.contour(gx, gy, d.reshape(gx.shape), levels=[safety_m], colors="tab:red", linestyles=":",
                       linewidths=1.0, zorder=4)
    if track is not None and len(track):
        ax.plot(*track.T, "-", color="tab:blue", lw=2.0, zorder=3)
    (tx, ty), (ex, ey) = enc.track_xy, enc.edge_xy
    ax.plot([tx, ex], [ty, ey], "-", color="black", lw=1.2, marker="o", ms=3, zorder=6)
    text = f"{enc.distance_m:.1f} m"
    ax.annotate(text, ((tx + ex) / 2, (ty + ey) / 2), xytext=(8, 8), textcoords="offset points", fontsize=9,
                zorder=7, bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.6", "alpha": 0.9})
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal", adjustable="box")
    ax.tick_params(labelsize=7)
    ax.grid(True, alpha=0.3)
    ax.set_title(f"encounter {number}: {text}", fontsize=9)


def flight_figure(*, tps_xy: np.ndarray, labels: Sequence[str], planned_xy: np.ndarray,
                  track_xy: np.ndarray | None = None, obstacles: Sequence[tuple[float, float, float]] = (),
                  obstacle_polygons: Sequence[np.ndarray] = (),
                  known_obstacles: Sequence[tuple[float, float, float]] = (), safety_m: float = 0.0,
                  temporary_xy: np.ndarray | None = None, replanned_xy: Sequence[np.ndarray] = (),
                  title: str = "", encounter_m: float = ENCOUNTER_M) -> Figure:
    """The flight picture as a Figure (see ``draw_flight``); encounter zooms in a column on the right."""
    track = None if track_xy is None else np.asarray(track_xy, dtype=float).reshape(-1, 2)
    encounters = find_encounters(track, circles=obstacles, polygons=obstacle_polygons, known=known_obstacles,
                                 within_m=encounter_m)
    if encounters:
        rows = max(len(encounters), 2)  # one or two zooms: each half the map's height, not a tall strip
        column_in = MAP_IN / rows + 0.5
        fig = Figure(figsize=(MAP_IN + column_in, MAP_IN), dpi=DPI, layout="constrained")
        grid = fig.add_gridspec(rows, 2, width_ratios=[MAP_IN, column_in])
        ax = fig.add_subplot(grid[:, 0])
        panels = [fig.add_subplot(grid[i, 1]) for i in range(len(encounters))]
    else:
        fig = Figure(figsize=(MAP_IN, MAP_IN), dpi=DPI, layout="constrained")
        ax, panels = fig.add_subplot(), []
    ax.plot(*np.asarray(planned_xy).T, "--", color="0.55", lw=1.2, label="pre-planned route", zorder=1)
    for i, route in enumerate(replanned_xy):
        ax.plot(*np.asarray(route).T, "-", color="tab:green", lw=1.4, alpha=0.8,
                label="replanned route" if i == 0 else None, zorder=2)
    if track is not None and len(track):
        ax.plot(*track.T, "-", color="tab:blue", lw=2.0, label="flown track", zorder=3)
    _draw_obstacles(ax, obstacles, obstacle_polygons, known_obstacles, safety_m, labels=True)
    tps = np.asarray(tps_xy)
    ax.scatter(*tps.T, s=60, color="black", zorder=5, label="target point")
    for (x, y), label in zip(tps, labels, strict=True):
        ax.annotate(label.replace("TP ", ""), (x, y), xytext=(6, 6), textcoords="offset points", fontsize=10)
    ax.scatter([0], [0], marker="s", s=110, color="tab:purple", zorder=6, label="Home")
    if temporary_xy is not None and len(temporary_xy):
        ax.scatter(*np.asarray(temporary_xy).T, marker="x", s=80, color="tab:orange", zorder=6,
                   label="temporary TP")
    for number, (enc, panel) in enumerate(zip(encounters, panels, strict=True), 1):
        # The zoom's number beside its pass on the map, to tell which is which.
        ax.annotate(str(number), enc.track_xy, xytext=(-12, -14), textcoords="offset points", fontsize=9,
                    fontweight="bold", zorder=7)
        _draw_encounter(panel, number, enc, track=track, obstacles=obstacles, polygons=obstacle_polygons,
                        known=known_obstacles, safety_m=safety_m)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    return fig


def draw_flight(path: str | Path, *, tps_xy: np.ndarray, labels: Sequence[str], planned_xy: np.ndarray,
                track_xy: np.ndarray | None = None, obstacles: Sequence[tuple[float, float, float]] = (),
                obstacle_polygons: Sequence[np.ndarray] = (),
                known_obstacles: Sequence[tuple[float, float, float]] = (), safety_m: float = 0.0,
                temporary_xy: np.ndarray | None = None, replanned_xy: Sequence[np.ndarray] = (),
                title: str = "", encounter_m: float = ENCOUNTER_M) -> None:
    """Write ``path`` (PNG). Coordinates are local ENU metres around Home (0, 0); obstacles are
    circles (x, y, r) or polygons ((k, 2) corners). A pass within ``encounter_m`` of an obstacle's
    edge gets a zoom beside the map (0: none)."""
    save_figure(flight_figure(tps_xy=tps_xy, labels=labels, planned_xy=planned_xy, track_xy=track_xy,
                              obstacles=obstacles, obstacle_polygons=obstacle_polygons,
                              known_obstacles=known_obstacles, safety_m=safety_m, temporary_xy=temporary_xy,
                              replanned_xy=replanned_xy, title=title, encounter_m=encounter_m), path)
