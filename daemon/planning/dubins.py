"""Dubins paths: the shortest way between two poses for a vehicle that turns no tighter than a radius.

A fixed wing at cruise is such a vehicle (radius ``FlyingModel.turn_radius_m``). Between a start pose
and an end pose the shortest path is one of six words of at most three pieces, each a left (L) or
right (R) arc of the radius or a straight (S): LSL, RSR, LSR, RSL, RLR, LRL (Dubins 1957; the
closed forms of Shkel & Lumelsky 2001). All six are computed at once over numpy arrays of poses.

Headings are radians counter-clockwise from east, as ``planning.flown``'s poses. A tour through
points whose heading at each point is free is priced by choosing the headings from ``HEADINGS``
directions per point by dynamic programming (the heading discretisation of the Dubins TSP).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from pathguard.planning.flown_order import near_lists, neighbour_moves  # the flown search's moves

TWO_PI = 2.0 * math.pi
EPS = 1e-9  # a word that exists only just (a straight of length 0) is not lost to rounding
HEADINGS = 8  # directions tried at each point of a tour


@dataclass(frozen=True)
class DubinsPath:
    word: str  # "LSL", "RSR", "LSR", "RSL", "RLR" or "LRL"
    pieces_m: tuple[float, float, float]  # the length of each piece

    @property
    def length_m(self) -> float:
        return float(sum(self.pieces_m))


WORDS = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")


def _mod(x: np.ndarray) -> np.ndarray:
    return np.mod(x, TWO_PI)


def _pieces(d: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(6, 3, ...) the normalised pieces (arcs in radians, the straight in radii) of each word, NaN where
    the word does not exist; ``d`` the distance in radii, ``a`` and ``b`` the headings off the line."""
    sa, sb, ca, cb = np.sin(a), np.sin(b), np.cos(a), np.cos(b)
    cab = np.cos(a - b)
    out = np.full((6, 3, *np.shape(d)), np.nan)
    with np.errstate(invalid="ignore"):
        # LSL
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
        tmp = np.arctan2(cb - ca, d + sa - sb)
        ok = p2 >= -EPS
        out[0] = np.where(ok, [_mod(tmp - a), np.sqrt(np.maximum(p2, 0.0)), _mod(b - tmp)], np.nan)
        # RSR
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
        tmp = np.arctan2(ca - cb, d - sa + sb)
        ok = p2 >= -EPS
        out[1] = np.where(ok, [_mod(a - tmp), np.sqrt(np.maximum(p2, 0.0)), _mod(tmp - b)], np.nan)
        # LSR
        p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0.0))
        tmp = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        ok = p2 >= -EPS
        out[2] = np.where(ok, [_mod(tmp - a), p, _mod(tmp - _mod(b))], np.nan)
        # RSL
        p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0.0))
        tmp = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        ok = p2 >= -EPS
        out[3] = np.where(ok, [_mod(a - tmp), p, _mod(b - tmp)], np.nan)
        # RLR
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        ok = np.abs(c) <= 1.0 + EPS
        p = _mod(TWO_PI - np.arccos(np.clip(c, -1.0, 1.0)))
        t = _mod(a - np.arctan2(ca - cb, d - sa + sb) + p / 2.0)
        out[4] = np.where(ok, [t, p, _mod(a - b - t + p)], np.nan)
        # LRL
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
        ok = np.abs(c) <= 1.0 + EPS
        p = _mod(TWO_PI - np.arccos(np.clip(c, -1.0, 1.0)))
        t = _mod(-a - np.arctan2(ca - cb, d + sa - sb) + p / 2.0)
        out[5] = np.where(ok, [t, p, _mod(_mod(b) - a - t + p)], np.nan)
    return out


def _normalised(x0, y0, h0, x1, y1, h1, radius_m):
    dx, dy = np.asarray(x1, dtype=float) - x0, np.asarray(y1, dtype=float) - y0
    theta = np.arctan2(dy, dx)
    return np.broadcast_arrays(np.hypot(dx, dy) / radius_m, _mod(np.asarray(h0, dtype=float) - theta),
                               _mod(np.asarray(h1, dtype=float) - theta))


def dubins_length(x0, y0, h0, x1, y1, h1, radius_m: float) -> np.ndarray:
    """Length of the shortest path from each pose (x0, y0, h0) to each (x1, y1, h1) (broadcast), turning on
    ``radius_m`` at the tightest."""
    d, a, b = _normalised(x0, y0, h0, x1, y1, h1, radius_m)
    return radius_m * np.nanmin(_pieces(d, a, b).sum(axis=1), axis=0)


def dubins_path(start: tuple[float, float, float], end: tuple[float, float, float], radius_m: float) -> DubinsPath:
    """The shortest path between two poses: its word and the length of each piece."""
    pieces = _pieces(*_normalised(*start, *end, radius_m))
    k = int(np.nanargmin(pieces.sum(axis=1)))
    return DubinsPath(WORDS[k], tuple(float(v) * radius_m for v in pieces[k]))


def sample_path(start: tuple[float, float, float], path: DubinsPath, radius_m: float, step_m: float = 1.0
                ) -> np.ndarray:
    """Poses (x, y, heading) along ``path`` from ``start`` every ``step_m`` and at its end."""
    x, y, h = start
    out = [(x, y, h)]
    for letter, length in zip(path.word, path.pieces_m, strict=True):
        n = max(1, math.ceil(length / step_m))
        ds = length / n
        for _ in range(n):
            if letter == "S":
                x, y = x + ds * math.cos(h), y + ds * math.sin(h)
            else:  # round the arc's centre, radius_m to the left (L) or the right (R)
                r = radius_m if letter == "L" else -radius_m
                cx, cy = x - r * math.sin(h), y + r * math.cos(h)
                h += ds / r
                x, y = cx + r * math.sin(h), cy - r * math.cos(h)
            out.append((x, y, h))
    return np.array(out)


def headings(count: int = HEADINGS) -> np.ndarray:
    return np.arange(count) * (TWO_PI / count)


def leg_lengths(xy: np.ndarray, radius_m: float, count: int = HEADINGS) -> np.ndarray:
    """(n, n, count, count) the Dubins length from point i at heading a to point j at heading b."""
    xy = np.asarray(xy, dtype=float)
    h = headings(count)
    x0, y0 = xy[:, 0][:, None, None, None], xy[:, 1][:, None, None, None]
    x1, y1 = xy[:, 0][None, :, None, None], xy[:, 1][None, :, None, None]
    return dubins_length(x0, y0, h[None, None, :, None], x1, y1, h[None, None, None, :], radius_m)


def path_length(legs: np.ndarray, path: list[int], *, first_heading: int | None = None) -> float:
    """The shortest Dubins flight along ``path`` (point indices) over ``leg_lengths``' table, a heading chosen
    at every point by dynamic programming; ``first_heading``: the index the first point is left at (None:
    free). A closed tour is a path whose last point is its first, free at both ends."""
    count = legs.shape[2]
    cost = np.zeros(count) if first_heading is None else np.where(np.arange(count) == first_heading, 0.0, np.inf)
    for i, j in itertools.pairwise(path):
        cost = np.min(cost[:, None] + legs[i, j], axis=0)
    return float(np.min(cost))


def improve_order(xy: np.ndarray, path: list[int], radius_m: float, *, count: int = HEADINGS,
                  near: int = 10, budget_s: float = 2.0) -> tuple[list[int], float]:
    """The Dubins TSP anchor: ``path`` (its first and last points stay) improved by the flown search's Or-opt
    and 2-opt moves (``flown_order.neighbour_moves``) toward each point's ``near`` nearest, priced by
    ``path_length`` (headings by dynamic programming), for at most ``budget_s`` of wall time. Returns the
    path and its Dubins length."""
    xy = np.asarray(xy, dtype=float)
    legs = leg_lengths(xy, radius_m, count)
    nearest = near_lists(xy, near)
    fixed = {path[0], path[-1]}
    cur, cost = list(path), path_length(legs, path)
    end = time.monotonic() + budget_s
    improved = True
    while improved and time.monotonic() < end:
        improved = False
        for v in (p for p in range(len(xy)) if p not in fixed):
            if time.monotonic() >= end:
                break
            for w in nearest[v]:
                for new, lo, hi in neighbour_moves(cur, int(v), int(w)):
                    if lo == 0 or hi == len(cur) - 1:
                        continue  # the ends stay
                    c = path_length(legs, new)
                    if c < cost - 1e-6:
                        cur, cost, improved = new, c, True
                        break
                else:
                    continue
                break
    return cur, cost
