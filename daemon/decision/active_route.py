"""Which uploaded mission item is which target point, and what remains to fly.

Every mission pathguard uploads is a list of legs: temporary TPs, detour points, target
points and the return Home. MISSION_ITEM_REACHED names an item by its seq; this table turns
that into "TP 7 visited" for whichever mission is on the vehicle.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pathguard.planning.obstacles import segments_clear

Role = Literal["home", "takeoff", "tp", "temp", "detour", "return"]


@dataclass(frozen=True)
class Leg:
    role: Role
    xy: tuple[float, float]
    tp: int | None = None  # index into the mission's TPs for role "tp"
    alt_m: float | None = None
    accept_m: float | None = None  # its NAV_WAYPOINT acceptance radius; None: [mission] acceptance_radius_m


@dataclass(frozen=True)
class RoutePlan:
    """One mission as uploaded: ``legs[i]`` is mission seq ``i + 1`` (seq 0 is Home)."""

    epoch: int
    source: str  # "initial", "nn", "sga", "failsafe", ...
    legs: tuple[Leg, ...]

    def role_of(self, seq: int) -> Leg | None:
        return self.legs[seq - 1] if 1 <= seq <= len(self.legs) else None

    def route_xy(self, from_seq: int = 1) -> np.ndarray:
        """The polyline still to fly from item ``from_seq`` (Home for the return)."""
        pts = [leg.xy for leg in self.legs[max(0, from_seq - 1):] if leg.role != "takeoff"]
        return np.array(pts, dtype=float).reshape(-1, 2)

    def seq_of_tp(self, tp: int) -> int | None:
        for i, leg in enumerate(self.legs):
            if leg.role == "tp" and leg.tp == tp:
                return i + 1
        return None

    @property
    def waypoints(self) -> list[tuple[float, float, float | None]]:
        """(e, n, alt) of every leg flown as a waypoint (not takeoff, not the return)."""
        return [(*leg.xy, leg.alt_m) for leg in self.legs if leg.role in ("tp", "temp", "detour")]


def legs_from_route(waypoints_xy: np.ndarray, point_index: np.ndarray, tp_of_point: dict[int, int],
                    temp_points: set[int] = frozenset()) -> list[Leg]:
    """Legs for a planned route: points that are TPs become "tp" legs, detours "detour"."""
    legs = []
    for xy, idx in zip(np.asarray(waypoints_xy), np.asarray(point_index), strict=True):
        idx = int(idx)
        if idx < 0:
            legs.append(Leg("detour", (float(xy[0]), float(xy[1]))))
        elif idx in temp_points:
            legs.append(Leg("temp", (float(xy[0]), float(xy[1]))))
        elif idx in tp_of_point:
            legs.append(Leg("tp", (float(xy[0]), float(xy[1])), tp_of_point[idx]))
    return legs


def route_blocked(route_xy: np.ndarray, circles: list[tuple[float, float, float]], margin_m: float = 0.0) -> bool:
    """Does the polyline pass closer than ``radius - margin`` to any circle's centre?"""
    if len(route_xy) < 2 or not circles:
        return False
    c = np.array(circles, dtype=float).reshape(-1, 3)
    return not segments_clear(route_xy[:-1], route_xy[1:], c[:, :2], np.maximum(0.0, c[:, 2] - margin_m)).all()


def clip_route(route_xy: np.ndarray, length_m: float) -> np.ndarray:
    """The polyline's first ``length_m``."""
    out, left = [route_xy[0]], length_m
    for a, b in itertools.pairwise(route_xy):
        d = float(np.hypot(*(b - a)))
        if d >= left:
            out.append(a + (b - a) * (left / max(d, 1e-9)))
            break
        out.append(b)
        left -= d
    return np.array(out)


def legs_past(legs: list[Leg], reached: set[int], pos_xy: tuple[float, float],
              heading_xy: tuple[float, float]) -> list[Leg] | None:
    """``legs`` after the TPs ``reached`` when they are the route's first TPs (the aircraft flew them in its
    order): from the first point still ahead of the aircraft (``heading_xy``) on the way to the next TP. None
    when the route visits them in another order, or none remain."""
    tps = [k for k, leg in enumerate(legs) if leg.role == "tp"]
    if not reached or len(tps) <= len(reached) or {legs[k].tp for k in tps[:len(reached)]} != reached:
        return None
    start, next_tp = tps[len(reached) - 1] + 1, tps[len(reached)]
    while start < next_tp and np.dot(np.subtract(legs[start].xy, pos_xy), heading_xy) < 0.0:
        start += 1  # a detour point behind: flown past already, or a loop back to it
    return list(legs[start:])
