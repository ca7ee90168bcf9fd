"""What the beams see, into the obstacle map: the obstacles a blocked sweep localizes, the returns
the horizontal beams and the up beam hold (mapped whether blocked or not), and the obstacle on the track ahead that
the head beam has not blocked on (a crosswind's crab, a side beam's sighting), and the side the
side beams leave open.

The first sighting that may steer names an obstacle (one ``obstacle`` event) and opens an epoch.
Its event is held (``hold``) until the reflex is on the wire: writing an event costs ~0.2 ms.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from pathguard.configuration import LidarConfig
from pathguard.decision.obstacle_map import ObstacleMap, body_direction_enu
from pathguard.link.state import VehicleState

HORIZONTAL_SECTORS = ("head", "left", "right")
# What feeds the map: the horizontal beams, and the up beam, whose return ahead and above is a body that
# stands from the ground as far as anyone can tell (a tall wall's face it meets before the head does, turning
# toward it). The down beam's returns off a roof below are not in the way of level flight.
MAPPED_SECTORS = (*HORIZONTAL_SECTORS, "up")
MAP_PERSIST_M = 5.0  # a return mapped must be within this of the one a tick before (not a spike)
COURSE_WINDOW_S = 1.0  # the track over the ground is measured over this much flight
TRACK_PASS_M = 5.0  # a mapped obstacle whose edge the track passes closer than this is on the track
OPEN_SIDE_M = 5.0  # side returns closer than this to each other say nothing of which side is open
FLAT_M = 1.0  # a fan's side return nearer than the nose's by this: the obstacle comes toward the aircraft there


def open_side(sweep: Any) -> str | None:
    """The side whose beam meets nothing (or meets it further off, by OPEN_SIDE_M or more): what the
    head saw runs on toward the other side. None: no evidence either way."""
    def reach(name: str) -> float:
        s = sweep[name]
        seen = s.valid and not s.ground and s.range_m is not None and math.isfinite(s.range_m)
        return s.range_m if seen else math.inf

    left, right = reach("left"), reach("right")
    if left == right or abs(left - right) < OPEN_SIDE_M:  # inf == inf: neither beam meets anything
        return None
    return "left" if left > right else "right"


def _fan(sweep: Any) -> tuple[float, float, float] | None:
    """Head's fan: the latest return left of the nose, on it and right of it (inf: nothing met)."""
    rays = {r.part: r.range_m for r in sweep["head"].rays}
    if not {-1, 0, 1} <= rays.keys():
        return None
    left, centre, right = (math.inf if rays[k] is None else rays[k] for k in (-1, 0, 1))
    return left, centre, right


def fan_side(sweep: Any) -> str | None:
    """The side to pass what head's fan meets, when the fan says: a return left or right of the nose that is
    nearer than the nose's own (by FLAT_M or more) means the obstacle comes toward the aircraft on that side
    (the nose meets its flank, or a face angled across the track: turning the other way, the aircraft is
    parallel to it sooner, 90 degrees less its angle against 90 plus it), so the other side. A body whose
    sides curve away from the nose's return (a tower met near its front) says nothing: which way round it is
    for the route to say. None also with no fan, or both sides alike."""
    fan = _fan(sweep)
    if fan is None:
        return None
    left, centre, right = fan
    near = min(left, right)
    if not math.isfinite(near) or near > centre - FLAT_M or abs(left - right) < FLAT_M:
        return None
    return "right" if left < right else "left"


class Sightings:
    """The sweep and the pose into ``obstacles``; ``open_epoch()`` returns the epoch a new obstacle opens."""

    def __init__(self, lidar: LidarConfig, obstacles: ObstacleMap, events: Any, open_epoch: Callable[[], int],
                 hold: Callable[[str, dict[str, Any]], None]) -> None:
        self.lidar = lidar
        self.obstacles = obstacles
        self.events = events
        self.open_epoch = open_epoch
        self.hold = hold
        self.told: set[int] = set()  # obstacles an "obstacle" event has named
        self.head_obstacle: int | None = None  # the obstacle the head sector localized last
        self._mapped_by: dict[int, str] = {}  # the sector whose returns first mapped each obstacle
        self._returns: dict[str, float] = {}  # each horizontal sector's return at the last map tick
        self._track: deque[tuple[float, float, float]] = deque()  # (t, e, n) over the last COURSE_WINDOW_S

    def localize(self, sweep: Any, s: VehicleState, now: float) -> set[int]:
        """Obstacle ids the blocked horizontal sectors see; each new one is told and opens an epoch."""
        ids = set()
        for name in HORIZONTAL_SECTORS:
            sector = sweep[name]
            if not (sector.blocked and sector.range_m is not None):
                continue
            obstacle, _ = self._hit(name, self._azimuth(sector), sector.range_m, s, now)
            for ray in sector.rays:  # the fan's other returns shape it (and may belong to another)
                if ray.range_m is not None and ray.azimuth_deg != sector.azimuth_deg:
                    self._hit(name, ray.azimuth_deg, ray.range_m, s, now)
            ids.add(obstacle.id)
            if name == "head":
                self.head_obstacle = obstacle.id
            self.tell(obstacle, name, sector.range_m)  # mapped before from passing returns: told now
        return ids

    def tell(self, obstacle: Any, sector: str, range_m: float, **why: Any) -> None:
        """The first sighting that may steer names the obstacle (an "obstacle" event, once) and opens an epoch."""
        if obstacle.id in self.told:
            return
        self.told.add(obstacle.id)
        epoch = self.open_epoch()
        self.hold("obstacle", {"sector": sector, **why, "range_m": round(range_m, 2), "epoch": epoch,
                               **obstacle.as_dict()})

    def mapped_by(self, obstacle_id: int) -> str:
        """The sector whose returns first mapped the obstacle ("track" if none did)."""
        return self._mapped_by.get(obstacle_id, "track")

    def map_returns(self, sweep: Any, s: VehicleState, now: float, *, flying: bool) -> None:
        """Every return the horizontal beams and the up beam hold for two ticks feeds the map (at the tick's rate, as
        ArduPilot's AP_OADatabase throttles its feed), blocked or not: a wall passed on the side is
        mapped along its length, and a replan avoids what was seen, not only what was steered for.
        One tick's return alone (a spike) is not mapped."""
        returns: dict[tuple[str, int], float] = {}
        if not flying:
            self._returns = returns
            return
        for name in MAPPED_SECTORS:
            sector = sweep[name]
            if not sector.valid:
                continue
            rays = sector.rays or (() if sector.ground else ((0, self._azimuth(sector), sector.range_m),))
            for part, azimuth, range_m in rays:  # each part of the window held apart: a fan's rays differ
                if range_m is None or not math.isfinite(range_m):
                    continue
                returns[name, part] = range_m
                before = self._returns.get((name, part))
                if before is None or abs(before - range_m) > MAP_PERSIST_M:
                    continue
                obstacle, new = self._hit(name, azimuth, range_m, s, now)
                if new:
                    self._mapped_by[obstacle.id] = name
                    self.events.emit("obstacle_mapped", sector=name, range_m=round(range_m, 2), **obstacle.as_dict())
        self._returns = returns

    def course(self, s: VehicleState, now: float) -> np.ndarray | None:
        """Unit vector of the track over the ground (from the last second's positions): in a crosswind
        the nose, and so the head beam, points up to asin(wind / airspeed) off where the aircraft goes."""
        self._track.append((now, s.e_m, s.n_m))
        while len(self._track) > 2 and now - self._track[0][0] > COURSE_WINDOW_S:
            self._track.popleft()
        _, e0, n0 = self._track[0]
        d = np.array([s.e_m - e0, s.n_m - n0])
        moved = float(np.hypot(*d))
        return d / moved if moved > 2.0 else None

    def on_track(self, s: VehicleState, course: np.ndarray, reach_m: float, answered: set[int]
                 ) -> tuple[Any, float] | None:
        """The first mapped obstacle not in ``answered`` on the track ahead, its edge within ``reach_m``
        (the head's block distance): (obstacle, distance to its edge), told as seen by the sector that
        mapped it, so the head's sighting of it later opens no new epoch."""
        pos = np.array([s.e_m, s.n_m], dtype=float)
        for o in self.obstacles.obstacles:
            if o.id in answered:
                continue
            v = np.array([o.x_m, o.y_m]) - pos
            along, lateral = float(v @ course), abs(float(v[0] * course[1] - v[1] * course[0]))
            if 0.0 < along - o.radius_m < reach_m and lateral < o.radius_m + TRACK_PASS_M:
                self.head_obstacle = o.id
                self.tell(o, self.mapped_by(o.id), along - o.radius_m, trigger="track")
                return o, along - o.radius_m
        return None

    def _azimuth(self, sector: Any) -> float:
        """The azimuth the sector's latest return was taken at (its centre, if not told)."""
        return self.lidar.sectors[sector.name].azimuth_deg if sector.azimuth_deg is None else sector.azimuth_deg

    def _hit(self, name: str, azimuth_deg: float, range_m: float, s: VehicleState, now: float) -> tuple[Any, bool]:
        """A return of sector ``name`` along body azimuth ``azimuth_deg``, from the pose in ``s``, into the map:
        (obstacle, new)."""
        ray = body_direction_enu(azimuth_deg, self.lidar.sectors[name].elevation_deg, s.roll_deg, s.pitch_deg,
                                 s.heading_deg)
        return self.obstacles.add_hit((s.e_m, s.n_m, s.alt_rel_m), ray, range_m, now)
