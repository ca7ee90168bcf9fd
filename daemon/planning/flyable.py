"""Detours checked by flying them: a route the aircraft's turns carry through an obstacle gets guide points.

A route round the known obstacles clears them as a polyline; the aircraft does not fly the
polyline. A TP beside an obstacle followed by a hairpin, or a detour point the turn overshoots,
swings the track into the keep-out. The check flies the route through ArduPlane's guidance
(``planning.flown``: L1, bank limit, acceptance radius) from the aircraft's pose and measures the
track against every obstacle's mapped radius plus the clearance and, given the head's block distance
(``RouteCheck.sight_m``), against the nose meeting a mapped body nearer than that (the head beam would
block there and the reflex break the route off). Where the track enters one, a
guide point is inserted before the waypoint being flown to, chosen among points round the
obstacle and round the waypoint the turn began at by flying each: the first that keeps the track
out to the next TP, the shortest flight among those. Waypoints are never moved or dropped, only
guide points added (``point_index`` -1, the planner's detour points).

A keep-out is narrowed to leave every point the route must take outside it (1 m short of the
nearest, never below the obstacle), as the planner's circles are; the daemon flies a TP inside one to
its aim outside it (``decision.route_legs``). What the lead (the detour already flying) does is not the
route's conflict: the route after it is checked.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pathguard.planning.flown import FlyingModel, TurnFirst, predict_flown
from pathguard.planning.obstacles import segments_clear
from pathguard.planning.problem import cumulative_m

CHECK_DT_S = 0.25  # flight step of the check: turns of 15-50 m are resolved to 2.5-5.5 m
ANGLES = 16  # candidate guide points round an obstacle, and half as many round the turn's waypoint


@dataclass(frozen=True)
class RouteCheck:
    """How to fly a route to check it: the aircraft, where it starts, what it must keep clear by."""

    model: FlyingModel
    accept_m: float
    clearance_m: float  # how far outside an obstacle's mapped radius the track must stay (the safety radius)
    start_xy: tuple[float, float] | None = None  # the aircraft; None: on the route's first point
    start_heading_rad: float | None = None  # CCW from east; None: along the first leg
    start_roll_rad: float = 0.0  # the bank it is in at the start (right wing down positive)
    turn_first: TurnFirst | None = None  # the reflex's GUIDED turn, flown from the start before the route
    lead_xy: tuple[tuple[float, float], ...] = ()  # flown before the route (temporary TPs): checked, never changed
    wind_en: tuple[float, float] = (0.0, 0.0)
    horizon_m: float = 1000.0  # how much of the route is flown
    max_guides: int = 4
    # A cap on the search's wall time, not its measure: every candidate is flown (one guide's search takes
    # about 0.12 s on a desktop core), so a loaded machine takes longer and finds the same guides. A search
    # cut at 0.3 s on a loaded CI worker kept a hairpin 42 m into a mast's keep-out; the whole search, the
    # same one at any load, clears it by 17 m.
    budget_s: float = 3.0
    # The head beam's block distance: a track whose nose points at a mapped body nearer than this is stopped
    # by the reflex however clear its turn passes (a hairpin after a TP beside it swings the nose across it).
    # 0: not checked.
    sight_m: float = 0.0


@dataclass(frozen=True, eq=False)
class Flyable:
    waypoints_xy: np.ndarray  # the route with its guide points
    point_index: np.ndarray  # -1 for a guide point
    guides: int  # guide points inserted
    clearance_m: float  # the flight's least clearance (track to mapped edge, less the required margin), horizon
    conflict: bool  # the flight still enters a keep-out within the horizon
    cut_short: bool = False  # with a conflict left, the wall-time cap stopped the search


def _required(bodies: np.ndarray, clearance_m: float, fixed_xy: np.ndarray) -> np.ndarray:
    """Each obstacle's keep-out radius: its radius plus the clearance, narrowed to leave ``fixed_xy`` outside."""
    r = bodies[:, 2] + clearance_m
    if len(fixed_xy):
        d = np.hypot(fixed_xy[:, None, 0] - bodies[None, :, 0], fixed_xy[:, None, 1] - bodies[None, :, 1]).min(axis=0)
        r = np.minimum(r, np.maximum(bodies[:, 2], d - 1.0))
    return r


@dataclass(frozen=True)
class _Flight:
    conflict_m: float  # metres flown when the track first entered a keep-out (inf: never)
    obstacle: int  # which (-1: none)
    target: int  # the waypoint being flown to then (index into the flown waypoints)
    margin_m: float  # least (distance to centre - keep-out radius) over the flight
    end_xy: np.ndarray  # where the flight ended
    length_m: float
    taken_m: np.ndarray
    taken_pose: np.ndarray  # (n, 3) where each waypoint was taken: e, n, heading CCW from east


def _fly(points: np.ndarray, check: RouteCheck, bodies: np.ndarray, keep_out: np.ndarray,
         pose: np.ndarray | None = None, max_m: float = math.inf, lead_end: int = 0) -> _Flight:
    """Fly ``points`` from the first (the aircraft, or the route's first point), or from ``pose`` (e, n,
    heading CCW from east) where the first was taken in a longer flight; ``max_m`` of it at most. Until
    waypoint ``lead_end`` is taken the flight is the lead's (the detour already flying, not the route's to
    change): where it goes then is no conflict of the route's."""
    if len(points) < 2:  # nothing to fly
        return _Flight(math.inf, -1, -1, math.inf, points[-1] if len(points) else np.zeros(2), 0.0,
                       np.zeros(len(points)), np.zeros((len(points), 3)))
    heading = check.start_heading_rad if pose is None else float(pose[2])
    pred = predict_flown(points, check.accept_m, check.model, start_heading_rad=heading, wind_en=check.wind_en,
                         dt_s=CHECK_DT_S, track_every_s=CHECK_DT_S,
                         start_xy=None if pose is None else (float(pose[0]), float(pose[1])), max_m=max_m,
                         start_roll_rad=check.start_roll_rad if pose is None else 0.0,
                         turn_first=check.turn_first if pose is None else None)
    track = pred.track_xy
    if not len(bodies):
        return _Flight(math.inf, -1, -1, math.inf, track[-1], pred.length_m, pred.taken_m, pred.taken_pose)


    gap = np.hypot(track[:, None, 0] - bodies[None, :, 0], track[:, None, 1] - bodies[None, :, 1]) - keep_out[None, :]
    if check.sight_m > 0.0:
        gap = np.minimum(gap, _sight_gap(track, bodies, check.sight_m))
    for j in np.flatnonzero(gap[0] < 0.0):  # the aircraft is in that keep-out now: leaving it is no conflict
        out = np.flatnonzero(gap[:, j] >= 0.0)
        gap[: out[0] if len(out) else len(gap), j] = np.inf
    if lead_end > 0:
        end = float(pred.taken_m[lead_end]) if lead_end < len(pred.taken_m) else math.nan
        gap[cumulative_m(track) <= np.nan_to_num(end, nan=math.inf)] = np.inf
    inside = np.flatnonzero((gap < 0.0).any(axis=1))
    margin = float(gap.min())
    if not len(inside):
        return _Flight(math.inf, -1, -1, margin, track[-1], pred.length_m, pred.taken_m, pred.taken_pose)
    i = int(inside[0])
    flown = cumulative_m(track)[i]
    taken = np.nan_to_num(pred.taken_m, nan=math.inf)
    target = int(np.count_nonzero(taken <= flown))
    return _Flight(float(flown), int(np.argmin(gap[i])), min(target, len(points) - 1), margin, track[-1],
                   pred.length_m, pred.taken_m,
                   pred.taken_pose)


def _sight_gap(track: np.ndarray, bodies: np.ndarray, sight_m: float) -> np.ndarray:
    """(track, bodies): how far short of ``sight_m`` the nose, along the track, meets each body (negative), or
    inf where it does not within that."""
    step = np.diff(track, axis=0)
    step = np.vstack([step, step[-1:]]) if len(step) else np.zeros((len(track), 2))
    norm = np.hypot(step[:, 0], step[:, 1])
    u = step / np.maximum(norm, 1e-9)[:, None]
    c = bodies[None, :, :2] - track[:, None, :]  # (k, m, 2)
    along = (c * u[:, None, :]).sum(axis=2)
    half = bodies[None, :, 2] ** 2 - ((c ** 2).sum(axis=2) - along ** 2)
    entry = along - np.sqrt(np.maximum(half, 0.0))
    seen = (half > 0.0) & (along > 0.0) & (entry < sight_m) & (norm[:, None] > 1e-9)
    return np.where(seen, np.maximum(entry, 0.0) - sight_m, np.inf)


def flown_margin_m(points_xy: np.ndarray, check: RouteCheck, bodies: list[tuple[float, float, float]],
                   max_m: float) -> float:
    """``points_xy`` flown from the check's start over ``max_m``: the track's least distance outside any
    body's keep-out (its mapped radius plus ``check.clearance_m``; negative: inside by that much). A keep-out
    the aircraft is in at the start counts only once the track has left it."""
    b = np.asarray(bodies, dtype=float).reshape(-1, 3)
    return _fly(np.asarray(points_xy, dtype=float).reshape(-1, 2), check, b, b[:, 2] + check.clearance_m,
                max_m=max_m).margin_m


def _within(points: np.ndarray, horizon_m: float) -> int:
    """How many of ``points`` the horizon takes in (one past it, so the last leg is flown whole)."""
    cum = cumulative_m(points)
    return int(min(len(points), np.searchsorted(cum, horizon_m) + 1))


def _stretch(points: np.ndarray, tp: int, leg_m: float) -> tuple[np.ndarray, float]:
    """``points`` up to the TP at ``tp`` and one past it, with the leg into the TP (and the one after) cut to
    ``leg_m``: the turns are checked, not the miles to a far TP; gives the metres cut from the leg into it."""
    out = [points[0]]
    left = 0.0
    for k in range(1, len(points)):
        leg = points[k] - out[-1]
        n = float(np.hypot(*leg))
        if k >= tp and n > leg_m:
            out.append(out[-1] + leg * (leg_m / n))
            if k == tp:
                left = n - leg_m
            break
        out.append(points[k])
    return np.array(out), left


def _candidates(body: np.ndarray, keep_out_m: float, corner: np.ndarray, turn_m: float) -> np.ndarray:
    """Guide points to try: round the obstacle half and one and a half turn radii outside its keep-out,
    and round the waypoint the turn began at, two and four turn radii off (a hairpin opened the other way)."""
    a = np.linspace(0.0, 2 * math.pi, ANGLES, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    return np.vstack([body[:2] + ring * (keep_out_m + f * turn_m) for f in (0.5, 1.5)]
                     + [corner + ring[::2] * f * turn_m for f in (2.0, 4.0)])


def _guides_to_try(pts: np.ndarray, off: int, places: list[int], obstacle: int, bodies: np.ndarray,
                   keep_out: np.ndarray, turn_m: float) -> list[tuple[int, np.ndarray]]:
    """(place, guide point) pairs worth flying: at each of ``places`` (into the route, after ``off`` flown
    points of ``pts``) the candidates round ``obstacle`` and round the waypoint before, less those inside a
    keep-out and those whose leg in or out crosses one (flown straight between its turns, the track goes
    through it: three quarters of the candidates). A keep-out a leg's own end lies in is no crossing: the
    flight starting in one only leaves it."""
    out = []
    for place in places:
        corner, after = pts[off + place - 1] if off + place >= 1 else pts[0], pts[off + place]
        ring = _candidates(bodies[obstacle], float(keep_out[obstacle]), corner, turn_m)
        ok = (np.hypot(ring[:, None, 0] - bodies[None, :, 0], ring[:, None, 1] - bodies[None, :, 1])
              >= keep_out).all(axis=1)
        for end in (corner, after):
            free = np.hypot(*(bodies[:, :2] - end).T) >= keep_out
            ok &= segments_clear(np.broadcast_to(end, ring.shape), ring, bodies[free, :2], keep_out[free])
        out.extend((place, g) for g in ring[ok])
    return out


def make_flyable(waypoints_xy: np.ndarray, point_index: np.ndarray, bodies: list[tuple[float, float, float]],
                 check: RouteCheck, cancel: Callable[[], bool] | None = None) -> Flyable:
    """``waypoints_xy`` (the route after ``check.lead_xy``) with guide points where its flight, from the
    check's start, enters an obstacle's keep-out (``bodies``: mapped x, y, radius). ``cancel``: the situation
    changed and nobody waits for this route (checked between candidates)."""
    route = np.asarray(waypoints_xy, dtype=float).reshape(-1, 2)
    index = np.asarray(point_index, dtype=int).reshape(-1)
    prefix = np.asarray([check.start_xy] if check.start_xy is not None else [], dtype=float).reshape(-1, 2)
    prefix = np.vstack([prefix, np.asarray(check.lead_xy, dtype=float).reshape(-1, 2)])
    off = len(prefix)  # flown waypoint off + k is the route's waypoint k
    b = np.asarray(bodies, dtype=float).reshape(-1, 3)
    lead = prefix[len(prefix) - len(check.lead_xy):]
    keep_out = _required(b, check.clearance_m, np.vstack([route[index >= 0], lead]))
    turn_m = check.model.turn_radius_m()
    deadline = time.perf_counter() + check.budget_s

    def flown(r: np.ndarray) -> np.ndarray:
        pts = np.vstack([prefix, r])
        return pts[:_within(pts, check.horizon_m)]

    lead_end = off - 1 if len(check.lead_xy) else 0
    best, guides = _fly(flown(route), check, b, keep_out, lead_end=lead_end), 0

    def stop() -> bool:
        return time.perf_counter() >= deadline or (cancel is not None and cancel())

    while best.obstacle >= 0 and guides < check.max_guides and not stop():
        at = best.target - off  # the route's waypoint being flown to when the track went in
        if at < 0 or best.target < 1:
            break  # in the lead (the detour already flying): not this route's to change
        # Before the waypoint flown to, or right after the TP the turn began at (taken all at once, the
        # detour points between were no help): a guide point opens the turn the other way.
        tps = [k for k in range(at) if index[k] >= 0]
        places = sorted({at, tps[-1] + 1} if tps else {at})
        next_tp = next((k for k in range(at, len(route)) if index[k] >= 0), len(route) - 1)
        pts = np.vstack([prefix, route])
        chosen, chosen_key = None, None
        for place, g in _guides_to_try(pts, off, places, best.obstacle, b, keep_out, turn_m):
            trial = np.insert(route, place, g, axis=0)
            # Flown from where the flight so far takes the waypoint before the guide, round the detour
            # to the TP after it (its leg cut to a few turns: a far TP is not this check's) and on.
            first = off + place - 1
            base = float(best.taken_m[first]) if first > 0 else 0.0
            stretch, left_m = _stretch(np.vstack([pts[first], trial[place:next_tp + 3]]),
                                       next_tp + 2 - place, 6.0 * turn_m + check.accept_m)
            f = _fly(stretch, check, b, keep_out, pose=best.taken_pose[first] if first > 0 else None)
            done = bool(np.isfinite(f.taken_m).all())
            cost = base + f.length_m + left_m
            key = (not (done and math.isinf(f.conflict_m)), cost if math.isinf(f.conflict_m) else -f.conflict_m)
            conflict = base + f.conflict_m
            if chosen_key is None or key < chosen_key:
                chosen, chosen_key = (trial, conflict, place), key
            if stop():
                break
        if chosen is None or chosen[1] <= best.conflict_m:
            break  # nothing flies further clear than what is there
        route, index = chosen[0], np.insert(index, chosen[2], -1)
        best = _fly(flown(route), check, b, keep_out, lead_end=lead_end)  # the whole horizon again, past the TP
        guides += 1
    cut_short = best.obstacle >= 0 and guides < check.max_guides and time.perf_counter() >= deadline
    return Flyable(route, index, guides, best.margin_m, best.obstacle >= 0, cut_short)
