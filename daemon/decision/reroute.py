"""The tactical layer: the NN reroute around an obstacle just seen.

Temporary TPs pass the (inflated) obstacle on the chosen side: one abreast of its near edge,
one past its far edge, both ``offset_m`` outside it. The first is never beyond the face the
beam met, less the safety radius: one return says nothing of how far a face runs to the side
(a wall), so the turn toward it must not cross where that face would stand. Then the route goes
to the nearest remaining TP whose leg does not cross the obstacle, and on by nearest neighbour, ending at Home
(Figure 6: TP 11 instead of TP 1, which lies behind the obstacle). When Table 1 leaves the side
open (both sides clear), the side is the one toward that TP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pathguard.planning.obstacles import segments_clear

Side = Literal["left", "right"]


def heading_vector(heading_deg: float) -> np.ndarray:
    """Unit east-north vector of a compass heading."""
    h = math.radians(heading_deg)
    return np.array([math.sin(h), math.cos(h)])


def side_of(position_xy, heading_deg: float, target_xy) -> Side:
    """Which side of the aircraft's heading a point lies on."""
    h = heading_vector(heading_deg)
    d = np.asarray(target_xy, dtype=float) - np.asarray(position_xy, dtype=float)
    return "left" if h[0] * d[1] - h[1] * d[0] > 0 else "right"


def layout_axis(position_xy, heading_deg: float, centre_xy, course=None) -> np.ndarray:
    """The unit vector a detour is laid out along: ``course`` when known, else the line of sight to
    ``centre_xy`` (the heading when on top of it)."""
    if course is not None and float(np.hypot(*course)) > 1e-6:
        return np.asarray(course, dtype=float) / float(np.hypot(*course))
    rel = np.asarray(centre_xy, dtype=float) - np.asarray(position_xy, dtype=float)
    norm = float(np.hypot(*rel))
    return rel / norm if norm > 1e-6 else heading_vector(heading_deg)


def away_side(position_xy, axis, centre_xy, radius_m: float) -> Side | None:
    """The side away from an obstacle the track passes beside: its centre more than its own ``radius_m``
    off the line along ``axis`` (a unit ENU vector, the track; None: not known) means that line already
    misses its body, and turning away clears it sooner than turning across it. None when the track meets
    its body (a tower on the leg, met by the nose): which way round is the route's to say."""
    if axis is None:
        return None
    rel = np.asarray(centre_xy, dtype=float) - np.asarray(position_xy, dtype=float)
    beside = float(rel @ np.array([axis[1], -axis[0]]))  # + right of the track
    if abs(beside) <= radius_m:
        return None
    return "left" if beside > 0 else "right"


def temporary_tps(position_xy, heading_deg: float, circle: tuple[float, float, float], side: Side,
                  offset_m: float, face_m: float | None = None, course=None) -> np.ndarray:
    """Two points that take the aircraft past ``circle`` (x, y, inflated radius) on ``side``; the first
    no further ahead than ``face_m`` (how far ahead the face seen stands along ``layout_axis``, less a
    margin) when given.

    Laid out square to ``course`` (the unit ENU vector of the track over the ground) when given, else to
    the line of sight to the obstacle: in a crosswind the nose, and the head beam with it, points off
    the track, and a wall across the track laid out square to the beam would have the first point's
    sideways step carry it past the face."""
    pos = np.asarray(position_xy, dtype=float)
    centre = np.array(circle[:2], dtype=float)
    radius = float(circle[2])
    rel = centre - pos
    axis = layout_axis(pos, heading_deg, centre, course)
    right = np.array([axis[1], -axis[0]])
    ahead, beside = float(rel @ axis), float(rel @ right)
    step = beside + (radius + offset_m) * (1.0 if side == "right" else -1.0)
    along = ahead - radius * 0.5
    if face_m is not None:
        along = min(along, max(0.0, face_m))
    abreast = pos + axis * along + right * step
    beyond = pos + axis * (ahead + radius) + right * step
    return np.vstack([abreast, beyond])


@dataclass(frozen=True)
class Reroute:
    side: Side
    temporary_xy: np.ndarray  # (k, 2) temporary TPs (one or two), in flying order
    next_tp: int  # index (into the remaining TPs) of the nearest TP, flown after the temporary ones


def nearest_reachable(from_xy, points_xy: np.ndarray, circle: tuple[float, float, float]) -> int:
    """The nearest point whose straight leg from ``from_xy`` clears ``circle`` (any point if none does).

    The TP behind the obstacle is the one whose leg is blocked: NN looks past it (Figure 6 diverts
    to TP 11 rather than fly round the obstacle to TP 1).
    """
    pts = np.asarray(points_xy, dtype=float)
    start = np.broadcast_to(np.asarray(from_xy, dtype=float), pts.shape)
    clear = segments_clear(start, pts, np.array([circle[:2]]), np.array([circle[2]]))
    d = np.hypot(*(pts - start).T)
    if clear.any():
        d = np.where(clear, d, np.inf)
    return int(np.argmin(d))


def plan_reroute(position_xy, heading_deg: float, circle: tuple[float, float, float],
                 remaining_xy: np.ndarray, side: Side | None, offset_m: float, face_m: float | None = None,
                 course=None, home_xy=None) -> Reroute:
    """Temporary TPs on ``side`` and the TP to rejoin at: the nearest one reachable without crossing
    the obstacle. With ``side`` None (Table 1 leaves it open) the side is the one toward that TP.
    The second temporary TP (past the far edge) is kept only when the leg from the first to that
    TP would still cross the obstacle. With no TP left the goal is Home (``home_xy``, default the
    origin; ``next_tp`` -1): an obstacle met after the last TP, Home behind, is turned from toward
    Home, not flown round to its far side. ``face_m``, ``course``: see ``temporary_tps``."""
    home_only = not len(remaining_xy)  # Home is then the one point to rejoin at
    goals = np.zeros((1, 2)) if home_xy is None else np.asarray(home_xy, dtype=float).reshape(1, 2)
    goals = goals if home_only else remaining_xy
    if side is None:
        next_tp = nearest_reachable(position_xy, goals, circle)
        side = side_of(position_xy, heading_deg, goals[next_tp])
        temp = temporary_tps(position_xy, heading_deg, circle, side, offset_m, face_m, course)
    else:
        temp = temporary_tps(position_xy, heading_deg, circle, side, offset_m, face_m, course)
        next_tp = nearest_reachable(temp[-1], goals, circle)
    leg = segments_clear(temp[:1], goals[next_tp][None, :], np.array([circle[:2]]), np.array([circle[2]]))
    return Reroute(side, temp[:1] if leg.all() else temp, -1 if home_only else next_tp)
