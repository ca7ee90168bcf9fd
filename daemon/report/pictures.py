"""A flight record's two pictures: ``route.png`` (the map, with a zoom on each close pass by an
obstacle) and ``timeline.png`` (the flight against time). Drawn from whatever the record holds: a
record cut short, or one without samples, still gets both pictures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from pathguard.report.record import FlightReview
from pathguard.report.route_png import ENCOUNTER_M, flight_figure, save_figure
from pathguard.report.timeline_png import draw_timeline

DEFAULT_SAFETY_M = 10.0  # the configuration's default safety radius, for a summary that omits it
HOME_TOLERANCE_M = 0.5  # a route starting this close to Home already starts there


def _float(value: Any, default: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return default
    return number if math.isfinite(number) else default


def safety_radius(review: FlightReview) -> float:
    """The safety radius the flight was flown with, as far as its summary says."""
    return _float(review.summary.get("safety_radius_m"), DEFAULT_SAFETY_M)


def flight_title(review: FlightReview) -> str:
    """Name, outcome, TPs visited/planned, reroutes and minimum clearance: the parts the summary has."""
    s = review.summary
    parts: list[str] = []
    if "completed" in s:
        parts.append("completed" if s["completed"] else "NOT completed")
    visited, planned = s.get("tps_visited"), s.get("tps_planned")
    if visited is not None or planned is not None:
        count = len(visited) if isinstance(visited, list | tuple) else visited
        parts.append(f"{'?' if count is None else count}/{'?' if planned is None else planned} TPs")
    if s.get("reroutes") is not None:
        parts.append(f"{s['reroutes']} reroutes")
    if s.get("min_clearance_m") is not None:
        parts.append(f"min clearance {s['min_clearance_m']} m")
    return f"{review.name}: {', '.join(parts)}" if parts else review.name


def _planned(review: FlightReview) -> np.ndarray:
    """The first route made active, from Home; with none recorded, Home -> TPs -> Home."""
    home = np.zeros((1, 2))
    first = next((r["xy"] for r in review.routes if len(r["xy"])), None)
    if first is None:
        return np.vstack([home, review.tps_xy, home])
    if np.hypot(*first[0]) > HOME_TOLERANCE_M:
        return np.vstack([home, first])
    return first


def _known(review: FlightReview) -> list[tuple[float, float, float]]:
    known = [(_float(o.get("x_m"), math.nan), _float(o.get("y_m"), math.nan), _float(o.get("radius_m"), math.nan))
             for o in review.known_obstacles]
    return [o for o in known if all(map(math.isfinite, o))]  # a damaged entry is left out, not drawn at NaN


def route_figure(review: FlightReview, *, safety_m: float | None = None,
                 encounter_m: float = ENCOUNTER_M) -> Figure:
    """The route picture of ``review`` as a Figure."""
    s = review.samples
    track = np.column_stack([s.e, s.n]).reshape(-1, 2)
    track = track[np.isfinite(track).all(axis=1)]
    tps = review.tps_xy.reshape(-1, 2)
    # The mission line may be missing or disagree with the TPs: a label per TP, never a mismatch.
    labels = [review.labels[i] if i < len(review.labels) else f"TP{i + 1}" for i in range(len(tps))]
    first = next((i for i, r in enumerate(review.routes) if len(r["xy"])), len(review.routes))
    replanned = [r["xy"] for r in review.routes[first + 1:] if len(r["xy"])]
    return flight_figure(tps_xy=tps, labels=labels, planned_xy=_planned(review), track_xy=track,
                         obstacles=review.world_circles, obstacle_polygons=review.world_polygons,
                         known_obstacles=_known(review),
                         safety_m=safety_radius(review) if safety_m is None else safety_m,
                         temporary_xy=review.temporary_xy, replanned_xy=replanned, title=flight_title(review),
                         encounter_m=encounter_m)


def draw_pictures(review: FlightReview, out_dir: str | Path | None = None, *, safety_m: float | None = None,
                  encounter_m: float = ENCOUNTER_M) -> dict[str, Path]:
    """Write ``route.png`` and ``timeline.png`` into ``out_dir`` (default the record's folder), each
    atomically; returns {"route": path, "timeline": path}."""
    out = Path(out_dir) if out_dir is not None else review.folder
    out.mkdir(parents=True, exist_ok=True)
    safety = safety_radius(review) if safety_m is None else safety_m
    paths = {"route": out / "route.png", "timeline": out / "timeline.png"}
    save_figure(route_figure(review, safety_m=safety, encounter_m=encounter_m), paths["route"])
    draw_timeline(review, paths["timeline"], safety_m=safety)
    return paths
