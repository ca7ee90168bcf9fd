"""The problem the tour algorithms see: a cost matrix and the nodes whose place is fixed.

Every problem form is turned into one closed tour, so one set of operators and one local search
serve them all:

- closed from ``start``: the tour itself; ``start`` comes first.
- open from ``start`` (free end): a dummy node joins ``start`` at no cost and every other node at a
  penalty that no move can recoup, so the dummy always sits next to ``start`` and its other
  neighbour is the path's free end.
- open from ``start`` to ``end``: the dummy costs nothing to ``start`` and ``end`` only, which
  pins both ends of the path.

Tours of the closed form are lists that begin with the ``fixed`` prefix: ``[start]``,
``[start, dummy]`` or ``[start, dummy, end]``. The path read back is ``start`` then the rest of
the cycle away from the dummy.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def validate_points(points: object) -> np.ndarray:
    """Points as an (n, 2) float array, or ValueError saying what is wrong with them."""
    try:
        xy = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"points must be an (n, 2) array of numbers: {exc}") from None
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"points must be an (n, 2) array, found shape {xy.shape}")
    if xy.shape[0] < 2:
        raise ValueError(f"a tour needs at least 2 points, found {xy.shape[0]}")
    bad = ~np.isfinite(xy).all(axis=1)
    if bad.any():
        raise ValueError(f"points must be finite: point {int(np.flatnonzero(bad)[0])} is {xy[bad][0].tolist()}")
    return xy


def check_index(name: str, value: object, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 0 <= int(value) < n:
        raise ValueError(f"{name} must be a point index in 0..{n - 1}, found {value!r}")
    return int(value)


def distance_matrix(xy: np.ndarray) -> np.ndarray:
    diff = xy[:, None, :] - xy[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def cumulative_m(xy: np.ndarray) -> np.ndarray:
    """Metres along the polyline ``xy`` at each of its points (0 at the first)."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


@dataclass(frozen=True)
class Problem:
    """A closed-tour problem over ``m`` nodes (the points, plus one dummy for open paths)."""

    cost: np.ndarray  # (m, m) symmetric, zero diagonal
    n: int  # real points; node n (if any) is the dummy
    start: int
    end: int | None
    closed: bool

    @property
    def m(self) -> int:
        return self.cost.shape[0]

    @property
    def fixed(self) -> list[int]:
        if self.closed:
            return [self.start]
        if self.end is None:
            return [self.start, self.n]
        return [self.start, self.n, self.end]

    @property
    def free(self) -> list[int]:
        pinned = set(self.fixed)
        return [i for i in range(self.m) if i not in pinned]

    def path(self, tour: Sequence[int]) -> list[int]:
        """The point order of a tour: ``start`` first, the dummy removed, the end last."""
        tour = list(tour)
        i = tour.index(self.start)
        tour = tour[i:] + tour[:i]
        if self.closed:
            return tour
        if tour[1] == self.n:  # dummy right after start: the path runs the other way round
            tour = [tour[0], *reversed(tour[1:])]
        return [t for t in tour if t != self.n]

    def canonical(self, path: Sequence[int]) -> list[int]:
        """The tour (fixed prefix first) of a point order that begins at ``start``."""
        if self.closed:
            return list(path)
        body = list(path[1:])
        if self.end is not None:
            body.remove(self.end)
            return [self.start, self.n, self.end, *reversed(body)]
        return [self.start, self.n, *reversed(body)]

    def tour_cost(self, tour: Sequence[int]) -> float:
        t = np.asarray(tour)
        return float(self.cost[t, np.roll(t, -1)].sum())


EXACT_MAX_FREE = 8  # 8! = 40320 orders of the free nodes: a few milliseconds in numpy


def exact_optimum(problem: Problem) -> float | None:
    """The shortest tour's cost, by trying every order of the free nodes; None when there are too many
    (a search that reaches this cost may stop: no time it is given can find a shorter tour)."""
    free, fixed, c = problem.free, problem.fixed, problem.cost
    if len(free) > EXACT_MAX_FREE:
        return None
    prefix = float(sum(c[a, b] for a, b in itertools.pairwise(fixed)))
    if not free:
        return prefix + float(c[fixed[-1], fixed[0]])
    orders = np.array(list(itertools.permutations(free)), dtype=np.intp)
    total = (c[fixed[-1], orders[:, 0]] + c[orders[:, :-1], orders[:, 1:]].sum(axis=1) + c[orders[:, -1], fixed[0]])
    return prefix + float(total.min())


def make_problem(cost: np.ndarray, start: int, end: int | None, closed: bool) -> Problem:
    n = cost.shape[0]
    if closed:
        if end is not None and end != start:
            raise ValueError("a closed tour ends where it starts: pass end=None (or end=start) with closed=True")
        return Problem(cost, n, start, None, True)
    if end is not None and end == start:
        raise ValueError(f"an open path cannot end where it starts (start = end = {start})")
    finite = cost[np.isfinite(cost)]
    # More than any move's gain (at most three edges change), so no move ever unpins an end.
    penalty = 4.0 * float(finite.max(initial=0.0)) + 1.0
    m = n + 1
    full = np.zeros((m, m))
    full[:n, :n] = cost
    full[n, :n] = full[:n, n] = penalty
    full[n, start] = full[start, n] = 0.0
    if end is not None:
        full[n, end] = full[end, n] = 0.0
    full[n, n] = 0.0
    return Problem(full, n, start, end, False)
