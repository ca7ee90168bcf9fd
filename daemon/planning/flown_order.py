"""The visiting order for what a wing flies: local search priced by the flight, not by the polyline.

ArduPlane does not fly the polyline: it turns no tighter than its L1 guidance and bank limit allow
and takes a waypoint inside its acceptance radius or once past the line square to the leg
(``planning.flown``). A corner that is nothing on the polyline can cost a loop; a TP flown past
at 30 m is "Passed", not "Reached". The cost here is the flight itself: the predicted flown
length, plus ``passed_cost_m`` for every TP taken only by crossing its finish line.

Or-opt (one point moved next to one of its nearest neighbours, either side) and 2-opt (a stretch
reversed so that a point gains one of its neighbours) are priced by flying only the stretch
that changed, from the pose the current flight took the point before it at, up to ``WINDOW``
points past it: the flight is a Markov chain of legs, and a few legs on from a change it has
settled back onto the same lines. A move that gains in its window is confirmed by flying the
whole tour again (the window's end pose may differ a little) and kept only if the whole gains.

The seed is the SGA's Euclidean tour (Eq. 1), flown the way round that flies shorter (the polyline
is the same both ways, the turns are not): already short, and changed only where turning costs more
than the polyline saves.

Every price is the worst of three flights: in the air the model expects (ISA) and in air WARM_AIR
warmer. A search priced by one model finds the tours whose flight is shortest in that model, and
among them the knife edges where a turn a few percent wider (warmer air, a faster true airspeed)
misses its capture and loops: on survey100 at 22 m/s a tour searched in ISA alone was flown by
SITL 6 % over its prediction, one loop at a single corner, and predicted 20 % longer with its
turns 6 % wider.

Before the search, ``wider_acceptance`` picks the acceptance radius for the tour's TP waypoints.
ArduPlane turns for the next waypoint once inside it: at 15 m a fast aircraft turns late and swings
20-50 m past most TPs anyway; at twice that it turns on arcs that pass as close, and flies less.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from pathguard.planning.flown import DT_S, FlownPrediction, FlyingModel, predict_flown
from pathguard.planning.problem import distance_matrix

WINDOW = 2  # legs flown past a change before its price is read
WINDOW_DT_S = 0.2  # a window's flight step: coarser, as the whole flight confirms every move at the fine one
NEAR = 8  # candidate neighbours of each point
MAX_REVERSAL = 30  # longest stretch a 2-opt move reverses (a long one changes every turn in it)
GAIN_M = 0.5  # less is noise of the time step
# A point whose two legs the flight stretches less than this over the polyline is left where it is:
# the SGA's polyline is already short, so what a move can win back is what the turns waste.
WASTE_M = 10.0
# True airspeeds, over ISA's, that a tour's price is the worst of: SITL's air (17 K over ISA) is ~3 % faster,
# a hot day's more, and a turn flown a little wider than the model's must not cost a loop either.
WARM_AIR = (1.04, 1.08)
ACCEPT_STEPS = (1.0, 1.5, 2.0, 3.0)  # acceptance radii tried for the TP waypoints, times the mission's


@dataclass(frozen=True)
class FlownSearch:
    """What ``plan_route`` needs to improve a tour for its flight: the aircraft, the TPs' acceptance
    radius and the wall time to spend (after the SGA's own deadline)."""

    model: FlyingModel
    accept_m: float
    budget_s: float
    passed_cost_m: float = 0.0  # added per TP flown past beyond its acceptance radius
    accept_max_m: float = 0.0  # the widest acceptance radius the TP waypoints may get (``wider_acceptance``)


@dataclass(frozen=True, eq=False)
class FlownOrder:
    path: list[int]  # point indices, the first and the last as given
    prediction: FlownPrediction  # the path flown
    cost_m: float  # flown length + passed_cost_m per TP passed
    seed_cost_m: float  # the path as given, flown
    moves: int  # moves kept
    flights: int  # stretches flown to price moves
    accept_m: float = 0.0  # the acceptance radius the TP waypoints are flown with


class _Search:
    def __init__(self, xy: np.ndarray, path: list[int], model: FlyingModel, accept_m: float,
                 passed_cost_m: float, dt_s: float, should_stop: Callable[[], bool] = lambda: False) -> None:
        self.should_stop = should_stop
        self.xy = xy
        self.model = model
        self.accept = accept_m
        self.passed_cost = passed_cost_m
        self.dt = dt_s
        self.warm = [replace(model, tas_ratio=model.tas_ratio * k) for k in WARM_AIR]
        self.path = list(path)
        self.flight = self.fly(self.path)
        self.cost = self.price(self.path, self.flight, stoppable=False)
        self.flights = 0
        self.moves = 0
        self._windows: dict[tuple[int, int], float] = {}  # the current path's window costs

    def fly(self, path: list[int]) -> FlownPrediction:
        return predict_flown(self.xy[path], self.accept, self.model, dt_s=self.dt)

    def cost_of(self, p: FlownPrediction) -> float:
        if not np.isfinite(p.taken_m[-1]):
            return math.inf
        return p.length_m + self.passed_cost * p.passed

    def price(self, path: list[int], flight: FlownPrediction, stoppable: bool = True) -> float:
        """``path`` (flown as ``flight`` in the model's air) priced at the worst of that and warmer air; inf
        once the search is to stop (the budget holds to a flight, not to a move)."""
        worst = self.cost_of(flight)
        for model in self.warm:
            if stoppable and self.should_stop():
                return math.inf
            worst = max(worst, self.cost_of(predict_flown(self.xy[path], self.accept, model, dt_s=self.dt)))
        return worst

    def window_gain(self, new: list[int], lo: int, hi: int) -> float:
        """What the change of ``new[lo..hi]`` gains, flown from the point before it to WINDOW points past."""
        s, e = max(0, lo - 1 - WINDOW), min(len(new) - 1, hi + 1 + WINDOW)
        old = self._windows.get((s, e))
        if old is None:
            old = self._windows[(s, e)] = self.window_cost(self.path, s, e)
        return old - self.window_cost(new, s, e)

    def window_cost(self, path: list[int], s: int, e: int) -> float:
        """``path[s..e]`` flown from the pose the current flight took ``path[s]`` at."""
        pose = self.flight.taken_pose[s]
        if not np.isfinite(pose).all():
            return math.inf
        self.flights += 1
        return max(self.cost_of(predict_flown(self.xy[path[s:e + 1]], self.accept, model,
                                              dt_s=max(self.dt, WINDOW_DT_S), start_heading_rad=float(pose[2]),
                                              start_xy=(float(pose[0]), float(pose[1]))))
                   for model in (self.model, *self.warm))

    def try_move(self, new: list[int], lo: int, hi: int) -> bool:
        if hi - lo > MAX_REVERSAL or self.should_stop() or self.window_gain(new, lo, hi) <= GAIN_M:
            return False
        return self.try_whole(new)

    def try_whole(self, new: list[int]) -> bool:
        """Keep ``new`` if its whole flight costs less."""
        flight = self.fly(new)
        cost = self.price(new, flight) if self.cost_of(flight) < self.cost - GAIN_M else math.inf
        if cost >= self.cost - GAIN_M:
            return False
        self.path, self.flight, self.cost = new, flight, cost
        self._windows.clear()
        self.moves += 1
        return True

    def wasted_first(self) -> list[int]:
        """The inner points, those whose legs the flight stretches most over the polyline first."""
        around = wasted_m(self.xy[self.path], self.flight)
        return [self.path[k + 1] for k in np.argsort(-around, kind="stable") if around[k] > WASTE_M]

    def candidates(self, v: int, w: int) -> list[tuple[list[int], int, int]]:
        return neighbour_moves(self.path, v, w)


def wasted_m(waypoints_xy: np.ndarray, flight: FlownPrediction) -> np.ndarray:
    """(n - 2,) per inner waypoint, what the flight of its legs in and out stretches over their polyline."""
    straight = np.hypot(*np.diff(waypoints_xy, axis=0).T)
    waste = np.nan_to_num(np.diff(flight.taken_m) - straight, nan=np.inf)  # (legs,)
    return waste[:-1] + waste[1:]


def wider_acceptance(xy: np.ndarray, path: Sequence[int], model: FlyingModel, visit_m: float,
                     widest_m: float, dt_s: float = DT_S, should_stop: Callable[[], bool] = lambda: False) -> float:
    """The acceptance radius for the waypoints of ``path`` (either way round): of ``visit_m`` times
    ACCEPT_STEPS up to ``widest_m``, the one whose flight is shortest while leaving no more of its points
    outside ``visit_m`` of the track than the best flight at ``visit_m`` does. ``visit_m`` itself for a
    tour flown as drawn (no point's legs stretched WASTE_M over the polyline): it gains nothing there,
    and a wider radius would only cut its corners. ``should_stop``: the radii not yet flown are left out."""
    xy = np.asarray(xy, dtype=float)
    radii = sorted({visit_m, *(visit_m * k for k in ACCEPT_STEPS if visit_m * k <= widest_m)})
    if len(radii) < 2 or len(path) < 4:
        return visit_m
    ways = [list(path), list(path)[::-1]] if path[0] == path[-1] else [list(path)]

    def flights_at(radius: float) -> list[tuple[FlownPrediction, int, list[int]]]:
        """Each way's flight at ``radius`` and the points its track leaves outside ``visit_m``."""
        out = []
        for way in ways:
            if radius != visit_m and should_stop():
                break
            f = predict_flown(xy[way], radius, model, dt_s=dt_s, track_every_s=dt_s)
            if np.isfinite(f.taken_m[-1]):
                out.append((f, f.outside(xy[way[1:-1]], visit_m), way))
        return out

    at_visit = flights_at(visit_m)
    if not at_visit or all((wasted_m(xy[way], f) <= WASTE_M).all() for f, _, way in at_visit):
        return visit_m
    allowed = min(outside for _, outside, _ in at_visit)
    ok = [(f.length_m, radius) for radius in radii
          for f, outside, _ in (at_visit if radius == visit_m else flights_at(radius)) if outside <= allowed]
    return min(ok)[1]


def neighbour_moves(p: list[int], v: int, w: int) -> list[tuple[list[int], int, int]]:
    """Moves of path ``p`` that put ``v`` next to ``w``: Or-opt after and before it, and the 2-opt reversal;
    each with the first and last position it changed."""
    i, j = p.index(v), p.index(w)
    out = []
    rest = p[:i] + p[i + 1:]
    k = rest.index(w)
    for new in ([*rest[:k + 1], v, *rest[k + 1:]], [*rest[:k], v, *rest[k:]]):
        changed = [q for q in range(len(new)) if new[q] != p[q]]
        if changed:
            out.append((new, changed[0], changed[-1]))
    if j > i + 1:
        out.append((p[:i + 1] + p[i + 1:j + 1][::-1] + p[j + 1:], i + 1, j))
    elif j < i - 1:
        out.append((p[:j] + p[j:i][::-1] + p[i:], j, i - 1))
    return out


def near_lists(xy: np.ndarray, count: int = NEAR) -> list[list[int]]:
    d = distance_matrix(xy)
    np.fill_diagonal(d, np.inf)
    return np.argsort(d, axis=1)[:, :max(1, min(count, len(xy) - 1))].tolist()


def refine_flown(xy: np.ndarray, path: list[int], model: FlyingModel, accept_m: float, *,
                 passed_cost_m: float = 0.0, should_stop: Callable[[], bool] = lambda: False,
                 dt_s: float = DT_S, max_rounds: int = 10) -> FlownOrder:
    """Improve ``path`` (its first and last points stay) for the flight ``model`` makes of it."""
    xy = np.asarray(xy, dtype=float)
    search = _Search(xy, path, model, accept_m, passed_cost_m, dt_s, should_stop)
    seed_cost = search.cost
    fixed = {0, len(path) - 1}
    near = near_lists(xy)
    if path[0] == path[-1] and len(path) > 3:
        # A closed tour flown the other way round turns the other way at every TP: another flight.
        search.try_whole(path[::-1])
    for _ in range(max_rounds):
        kept = search.moves
        for v in search.wasted_first():
            if should_stop():
                break
            for w in near[v]:
                if should_stop():
                    break
                if search.path.index(w) in fixed:
                    continue
                if any(search.try_move(*c) for c in search.candidates(v, w)):
                    break
        if search.moves == kept or should_stop():
            break
    return FlownOrder(search.path, search.flight, search.cost, seed_cost, search.moves, search.flights, accept_m)
