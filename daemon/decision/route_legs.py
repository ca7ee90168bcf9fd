"""The legs of a reroute, built round every known obstacle: the detour (temporary TPs, then the hop
to the TP it commits to), nearest neighbour on from that TP to Home, and nearest neighbour from
wherever the aircraft is. Each obstacle is a circle inflated by the safety radius plus the
acceptance radius (a waypoint counts as reached that far before it, so detours are that much wider).

A keep-out never shrinks below the obstacle itself. A TP inside one is flown to its aim instead: the
nearest point outside every keep-out, as close to the TP as is safe (told once). Another point the
route must start or end at inside a margin (the aircraft, Home) narrows that keep-out down to the
obstacle's body at most; one within ``MIN_PASS_M`` of the body is reported once.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pathguard.configuration import Config
from pathguard.decision.active_route import Leg, legs_from_route
from pathguard.decision.obstacle_map import ObstacleMap
from pathguard.planning import plan_route

MIN_PASS_M = 3.0  # a point closer than this to an obstacle's edge is reported: its keep-out is all but gone
AIM_OUTSIDE_M = 1.0  # an aim lies this far outside the keep-out, so the planner sees it outside
AIM_RING_STEP_DEG = 5.0  # where keep-outs overlap, aims are sought on their edges at this step


class RouteLegs:
    """Legs over ``tps_xy`` (Home at the origin) round what ``obstacles`` holds, sized by ``cfg``."""

    def __init__(self, cfg: Config, tps_xy: np.ndarray, obstacles: ObstacleMap, events: Any,
                 labels: list[str] | None = None) -> None:
        self.cfg = cfg
        self.tps_xy = tps_xy
        self.obstacles = obstacles
        self.events = events
        self.labels = labels if labels is not None else [f"TP{i + 1}" for i in range(len(tps_xy))]
        self._inside_told: set[tuple[int, int]] = set()  # (obstacle, point) pairs reported inside an obstacle
        self._aims_told: set[tuple[int, int]] = set()  # (TP, obstacle) pairs reported flown to an aim

    @property
    def margin_m(self) -> float:
        return self.cfg.avoidance.safety_radius_m + self.cfg.mission.acceptance_radius_m

    def aims(self) -> np.ndarray:
        """Where each TP is flown to: the TP, or where it lies in a known obstacle's keep-out, the nearest
        point outside every keep-out (a TP beside a tower is passed at the safety margin, not at the tower)."""
        tps = np.asarray(self.tps_xy, dtype=float).reshape(-1, 2)
        found = self.obstacles.obstacles
        if not len(tps) or not found:
            return tps
        body = np.array([(o.x_m, o.y_m, o.radius_m) for o in found])
        keep = body[:, 2] + self.margin_m
        d = np.hypot(tps[:, None, 0] - body[None, :, 0], tps[:, None, 1] - body[None, :, 1])
        moved = np.flatnonzero((d < keep[None, :]).any(axis=1))
        if not len(moved):
            return tps
        out = tps.copy()
        angles = np.radians(np.arange(0.0, 360.0, AIM_RING_STEP_DEG))
        ring = (body[:, None, :2] + (keep + AIM_OUTSIDE_M)[:, None, None]
                * np.stack([np.cos(angles), np.sin(angles)], axis=-1)[None, :, :]).reshape(-1, 2)
        for i in moved:
            # the TP pushed straight out of each keep-out it lies in, and the keep-outs' edges where they overlap
            away = tps[i] - body[:, :2]
            norm = np.maximum(np.hypot(away[:, 0], away[:, 1]), 1e-9)
            radial = body[:, :2] + away / norm[:, None] * (keep + AIM_OUTSIDE_M)[:, None]
            cand = np.vstack([radial, ring])
            gap = np.hypot(cand[:, None, 0] - body[None, :, 0], cand[:, None, 1] - body[None, :, 1]) - keep[None, :]
            cand = cand[(gap >= AIM_OUTSIDE_M - 1e-6).all(axis=1)]
            if not len(cand):
                continue  # boxed in by keep-outs: flown to the TP itself, the circles narrowed round it
            aim = cand[int(np.argmin(np.hypot(cand[:, 0] - tps[i, 0], cand[:, 1] - tps[i, 1])))]
            out[i] = aim
            j = int(np.argmin(d[i] - body[:, 2]))
            if (int(i), found[j].id) not in self._aims_told:
                self._aims_told.add((int(i), found[j].id))
                self.events.emit("tp_aim_moved", tp=self.labels[i], obstacle=found[j].id,
                                 tp_clearance_m=round(float(d[i, j] - body[j, 2]), 1),
                                 aim_clearance_m=round(float(np.min(np.hypot(*(aim - body[:, :2]).T) - body[:, 2])), 1),
                                 moved_m=round(float(np.hypot(*(aim - tps[i]))), 1))
        return out

    def circles(self, keep_clear: np.ndarray) -> list[tuple[float, float, float]]:
        """The known obstacles as (x, y, radius) keep-outs that leave every point of ``keep_clear`` outside,
        narrowed no further than the obstacle itself unless a point lies in what was guessed of its body (the
        aircraft where the map put one, a temporary TP placed round another): a route must exist from it, and
        the point is reported."""
        out = []
        for o in self.obstacles.obstacles:
            r = o.radius_m + self.margin_m
            if len(keep_clear):
                d = np.hypot(keep_clear[:, 0] - o.x_m, keep_clear[:, 1] - o.y_m)
                nearest = float(np.min(d))
                # outside the body+1 m this never goes below the body; inside it, the point's evidence wins
                r = min(r, nearest - 1.0)
                if nearest - 1.0 < o.radius_m + MIN_PASS_M:
                    key = (o.id, int(np.argmin(d)))
                    if key not in self._inside_told:
                        self._inside_told.add(key)
                        self.events.emit("point_inside_obstacle", obstacle=o.id, distance_m=round(nearest, 1),
                                         radius_m=round(o.radius_m, 1))
            if r > 1.0:
                out.append((o.x_m, o.y_m, r))
        return out

    def from_next_tp(self, rr: Any, remaining: list[int]) -> tuple[np.ndarray, list[int]]:
        """Points of the route after the detour: the reroute's next TP first, the other TPs, Home last."""
        first = remaining[rr.next_tp]
        order = [first, *(tp for tp in remaining if tp != first)]
        return np.vstack([self.aims()[order], np.zeros((1, 2))]), order

    def detour(self, rr: Any, remaining: list[int]) -> list[Leg]:
        """Temporary TP 1, temporary TP 2 and any detour points from there to the next TP (with none left,
        to Home)."""
        temp = rr.temporary_xy
        return [Leg("temp", tuple(p)) for p in temp] + self.hop(temp[-1], remaining[rr.next_tp] if remaining else None)

    def hop(self, from_xy: np.ndarray, tp: int | None) -> list[Leg]:
        """The detour points from ``from_xy`` to TP ``tp`` (None: Home) round every known obstacle (none if
        the leg is clear)."""
        to_xy = np.zeros(2) if tp is None else self.aims()[tp]
        pair = np.vstack([np.asarray(from_xy, dtype=float)[None, :], to_xy[None, :]])
        circles = self.circles(pair)
        if not circles:
            return []
        hop = plan_route(pair, start=0, end=1, closed=False, algorithm="nn", obstacles=circles)
        return [Leg("detour", tuple(p)) for p, i in zip(hop.waypoints_xy, hop.point_index, strict=True) if i < 0]

    def of_route(self, xy: np.ndarray, index: np.ndarray, order: list[int]) -> list[Leg]:
        """A route over ``from_next_tp``'s points (its waypoints and their point index) as legs, Home left off."""
        return legs_from_route(xy[:-1], index[:-1], dict(enumerate(order)))

    def nn_on(self, rr: Any, remaining: list[int], detour: list[Leg]) -> list[Leg]:
        """``detour``, then nearest neighbour from the TP it commits to over the rest, round every known obstacle."""
        points, order = self.from_next_tp(rr, remaining)
        route = plan_route(points, start=0, end=len(points) - 1, closed=False, algorithm="nn",
                           obstacles=self.circles(points))
        return detour + self.of_route(route.waypoints_xy, route.point_index, order)

    def points_from(self, pos: np.ndarray, remaining: list[int]) -> np.ndarray:
        """Points of a route from ``pos`` over the remaining TPs to Home: ``pos`` first, Home last."""
        return _to_home(pos, self.aims()[remaining])

    def path_legs(self, xy: np.ndarray, index: np.ndarray, remaining: list[int]) -> list[Leg]:
        """A route over ``points_from``'s points (its waypoints and their point index) as legs, the
        start and Home left off."""
        return legs_from_route(xy[1:-1], index[1:-1], {k + 1: tp for k, tp in enumerate(remaining)})

    @staticmethod
    def given_points(pos: np.ndarray, legs: list[Leg]) -> np.ndarray:
        """Points of the route ``legs`` flown from ``pos``: ``pos`` first, the legs' points, Home last."""
        return _to_home(pos, np.array([leg.xy for leg in legs]))

    @staticmethod
    def given_legs(xy: np.ndarray, index: np.ndarray, legs: list[Leg]) -> list[Leg]:
        """A route over ``given_points``' points (its waypoints and their point index) as legs: each of
        ``legs`` as it was, the points added between them as detours, the start and Home left off."""
        out = []
        for p, i in zip(np.asarray(xy), np.asarray(index), strict=True):
            if i < 0:
                out.append(Leg("detour", (float(p[0]), float(p[1]))))
            elif 1 <= i <= len(legs):
                out.append(legs[int(i) - 1])
        return out

    def nn_from(self, pos: np.ndarray, remaining: list[int]) -> list[Leg]:
        """Nearest neighbour from ``pos`` over the remaining TPs to Home, round every known obstacle."""
        points = self.points_from(pos, remaining)
        route = plan_route(points, start=0, end=len(points) - 1, closed=False, algorithm="nn",
                           obstacles=self.circles(points))
        return self.path_legs(route.waypoints_xy, route.point_index, remaining)


def _to_home(pos: np.ndarray, via_xy: np.ndarray) -> np.ndarray:
    """``pos``, the points ``via_xy``, then Home (the origin): the points of a route flown from here."""
    return np.vstack([np.asarray(pos, dtype=float)[None, :], np.asarray(via_xy, dtype=float).reshape(-1, 2),
                      np.zeros((1, 2))])
