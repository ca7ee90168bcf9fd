"""What the aircraft will fly: a mission's waypoints flown through ArduPlane's guidance, predicted.

ArduPlane does not fly the polyline of its waypoints: it tracks each leg with L1 guidance, turns
no tighter than its bank limit and its L1 period allow, and takes a waypoint once within its
acceptance radius or past the line through it square to the leg (``verify_nav_wp``). A sharp
corner so becomes a loop. The prediction flies the waypoints through the same kinematic model
and guidance as the built-in simulator (``pathguard.flight_model``) and reports the length and
time of the track.

``FlyingModel.turn_radius_m`` is the tightest circle that guidance flies: the bank limit's
v^2 / (g tan bank), or the L1's T v / (4 pi zeta) when that is wider (``pathguard.aircraft``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pathguard import flight_model as fm
from pathguard.aircraft import flown_turn_radius_m

DT_S = 0.1
ALTITUDE_M = 50.0  # the model flies level; any height clear of the ground will do


@dataclass(frozen=True)
class FlyingModel:
    """How the aircraft flies a mission: its cruise, bank limit and L1 tuning (ArduPlane's names)."""

    airspeed_m_s: float = 10.0
    bank_limit_deg: float = 45.0
    navl1_period_s: float = 17.0
    navl1_damping: float = 0.75
    tas_ratio: float = 1.0  # true over equivalent airspeed where it flies (``flight_model.eas2tas``)

    @classmethod
    def of(cls, aircraft: object, airspeed_m_s: float | None = None, alt_amsl_m: float = 0.0) -> FlyingModel:
        """From an ``Aircraft`` (read from the autopilot) or an ``[aircraft]`` config section, flying at
        ``alt_amsl_m``. An ``Aircraft``'s bank is the one it may fly at that airspeed: near AIRSPEED_MIN
        ArduPlane's stall prevention leaves far less than ROLL_LIMIT_DEG (35.7 of 65 degrees at 11.1 m/s with
        SITL's AIRSPEED_MIN 10), and a turn predicted at the limit would come out 2-3 times too tight."""
        speed = airspeed_m_s or getattr(aircraft, "airspeed_cruise_m_s", None) or aircraft.airspeed_m_s  # type: ignore[attr-defined]
        bank_at = getattr(aircraft, "bank_deg", None)
        bank = bank_at(float(speed)) if callable(bank_at) else aircraft.bank_limit_deg  # type: ignore[attr-defined]
        return cls(float(speed), bank, aircraft.navl1_period_s,  # type: ignore[attr-defined]
                   aircraft.navl1_damping, fm.eas2tas(alt_amsl_m))  # type: ignore[attr-defined]

    def turn_radius_m(self) -> float:
        return flown_turn_radius_m(self.airspeed_m_s * self.tas_ratio, self.bank_limit_deg, self.navl1_period_s,
                                   self.navl1_damping)


# GUIDED's hard turn hands over to AUTO once the course points this near the first waypoint: the roll-out
# swings the nose on by about as much, and L1 closes the rest on a line it already points along.
ALIGN_RAD = math.radians(15.0)
MAX_TURN_RAD = 1.5 * math.pi  # a waypoint the circle never points at (inside it) ends the turn here


@dataclass(frozen=True)
class TurnFirst:
    """A GUIDED loiter flown before the waypoints (the reflex's hard turn): round ``center_xy`` at ``radius_m``
    until the course points within ALIGN_RAD of the first waypoint after the start, then AUTO."""

    center_xy: tuple[float, float]
    radius_m: float
    clockwise: bool

    @classmethod
    def beside(cls, pos_xy: tuple[float, float], course_ccw_rad: float, side: str, radius_m: float) -> TurnFirst:
        """The circle tangent to the course at the aircraft, on ``side`` ("left" or "right"): on it from the
        start, so AP_L1_Control flies it at the bank it needs, not at L1's capture of a distant point."""
        sign = 1.0 if side == "left" else -1.0
        cx = pos_xy[0] - sign * radius_m * math.sin(course_ccw_rad)
        cy = pos_xy[1] + sign * radius_m * math.cos(course_ccw_rad)
        return cls((cx, cy), radius_m, side == "right")


def course_error_rad(pos_xy: tuple[float, float], ve: float, vn: float, aim_xy: tuple[float, float]) -> float:
    """|angle| between the course over the ground and the bearing to ``aim_xy``."""
    bearing = math.atan2(aim_xy[1] - pos_xy[1], aim_xy[0] - pos_xy[0])
    course = math.atan2(vn, ve)
    return abs((bearing - course + math.pi) % (2 * math.pi) - math.pi)


@dataclass(frozen=True, eq=False)
class FlownPrediction:
    length_m: float
    time_s: float
    track_xy: np.ndarray  # (k, 2) ENU metres, one row a second (``track_every_s``)
    taken_m: np.ndarray  # (n,) metres flown when each waypoint was taken (0 for the first; NaN if never)
    # (n,) taken inside its acceptance radius (ArduPlane's "Reached waypoint"), not by crossing the line
    # square to the leg through it ("Passed waypoint"); the first counts as reached
    reached: np.ndarray | None = None
    taken_pose: np.ndarray | None = None  # (n, 3) e, n and heading (CCW from east) as each was taken

    def outside(self, points_xy: np.ndarray, radius_m: float) -> int:
        """Points the track never comes within ``radius_m`` of (as finely as ``track_every_s`` sampled it)."""
        return int(np.count_nonzero(closest_approach_m(self.track_xy, points_xy) > radius_m))

    @property
    def passed(self) -> int:
        """Waypoints taken only by crossing their finish line, never within the acceptance radius."""
        return 0 if self.reached is None else int(np.count_nonzero(~self.reached & np.isfinite(self.taken_m)))


def predict_flown(waypoints_xy: np.ndarray, accept_m: float | np.ndarray, model: FlyingModel, *,
                  start_heading_rad: float | None = None, wind_en: tuple[float, float] = (0.0, 0.0),
                  dt_s: float = DT_S, start_xy: tuple[float, float] | None = None,
                  track_every_s: float = 1.0, max_m: float = math.inf,
                  start_roll_rad: float = 0.0, turn_first: TurnFirst | None = None) -> FlownPrediction:
    """Fly ``waypoints_xy`` from the first (heading ``start_heading_rad``, CCW from east; default: along
    the first leg) to the last; ``accept_m`` per waypoint or one for all. ``start_xy``: the aircraft
    starts there instead of on the first waypoint (which it has just taken: the first leg is tracked
    from it), as when a stretch of a longer flight is flown again from the pose it was taken at.
    ``track_every_s``: how often the track is sampled (at least every step); ``max_m``: the flight stops
    after that many metres; ``start_roll_rad``: the bank it is in at the start (right wing down positive): a
    turn already rolled in is flown on, one the other way rolls out first; ``turn_first``: a GUIDED circle
    flown from the start until the course points at the first waypoint after it, the leg to it then
    tracked from where the turn ended (AUTO taken there)."""
    wp = np.asarray(waypoints_xy, dtype=float).reshape(-1, 2)
    if len(wp) < 2:
        return FlownPrediction(0.0, 0.0, wp.copy(), np.zeros(len(wp)))
    accept = np.broadcast_to(np.asarray(accept_m, dtype=float), (len(wp),))
    first = wp[1] - wp[0]
    ccw = math.atan2(first[1], first[0]) if start_heading_rad is None else start_heading_rad
    v = model.airspeed_m_s
    x0 = (float(wp[0, 0]), float(wp[0, 1])) if start_xy is None else (float(start_xy[0]), float(start_xy[1]))
    st, limits = _start(model, x0, ccw, wind_en, start_roll_rad)
    straight = float(np.hypot(*np.diff(wp, axis=0).T).sum())
    max_steps = int(10.0 * (straight + 10.0 * model.turn_radius_m() * len(wp)) / max(v, 1.0) / dt_s) + 100
    prev, target = (float(wp[0, 0]), float(wp[0, 1])), 1
    prev = fm.leg_start(x0, prev, (float(wp[1, 0]), float(wp[1, 1])))
    nu, due = 0.0, 0.0
    length = 0.0
    taken = np.full(len(wp), np.nan)
    taken[0] = 0.0
    reached = np.zeros(len(wp), dtype=bool)
    reached[0] = True
    poses = np.full((len(wp), 3), np.nan)
    poses[0] = (*x0, ccw)
    track = [(st.e_m, st.n_m)]
    steps = 0
    every = max(1, round(track_every_s / dt_s))
    if turn_first is not None:
        aim = (float(wp[1, 0]), float(wp[1, 1]))
        turn_m, turn_steps = _fly_turn(st, turn_first, model, limits, wind_en, dt_s, aim, MAX_TURN_RAD,
                                       max_steps, max_m, every, track)
        length, steps = length + turn_m, steps + turn_steps
        prev = (st.e_m, st.n_m)  # AUTO tracks the first leg from where it was entered
    while target < len(wp) and steps < max_steps and length < max_m:
        goal = (float(wp[target, 0]), float(wp[target, 1]))
        pos = (st.e_m, st.n_m)
        l1 = fm.l1_distance_m(st.groundspeed_m_s, model.navl1_period_s, model.navl1_damping)
        bank, nu = fm.l1_waypoint_bank(st, prev, goal, l1, model.navl1_damping, nu)
        fm.step(st, fm.Demand(bank_rad=bank, climb_m_s=0.0, airspeed_m_s=v), limits, wind_en, dt_s,
                model.tas_ratio)
        length += math.hypot(st.e_m - pos[0], st.n_m - pos[1])
        steps += 1
        if steps % every == 0:
            track.append((st.e_m, st.n_m))
        here = (st.e_m, st.n_m)
        due += dt_s
        while due >= fm.NAV_TICK_S - 1e-9 and target < len(wp):  # ArduPlane verifies a waypoint a tick
            due -= fm.NAV_TICK_S
            goal = (float(wp[target, 0]), float(wp[target, 1]))
            inside = math.hypot(goal[0] - here[0], goal[1] - here[1]) <= accept[target]
            if not (inside or fm.passed_finish_line(here, prev, goal)):
                due %= fm.NAV_TICK_S  # no move between this step's ticks: none takes it
                break
            taken[target] = length
            reached[target] = inside
            poses[target] = (*here, math.pi / 2 - st.heading_rad)
            prev, target = goal, target + 1
            if target < len(wp):
                prev = fm.leg_start(here, prev, (float(wp[target, 0]), float(wp[target, 1])))
    track.append((st.e_m, st.n_m))
    return FlownPrediction(length, steps * dt_s, np.array(track), taken, reached, poses)


def _start(model: FlyingModel, xy: tuple[float, float], ccw_rad: float, wind_en: tuple[float, float],
           roll_rad: float) -> tuple[fm.AircraftState, fm.Limits]:
    """The aircraft level at ``xy``, on ``ccw_rad`` (CCW from east) at the model's airspeed, and its limits."""
    v, vt = model.airspeed_m_s, model.airspeed_m_s * model.tas_ratio
    heading = (math.pi / 2 - ccw_rad) % (2 * math.pi)  # the model's heading is clockwise from north
    st = fm.AircraftState(e_m=xy[0], n_m=xy[1], u_m=ALTITUDE_M, heading_rad=heading, airspeed_m_s=v, on_ground=False,
                          ve_m_s=vt * math.sin(heading) + wind_en[0], vn_m_s=vt * math.cos(heading) + wind_en[1],
                          roll_rad=roll_rad)
    return st, fm.Limits(math.radians(model.bank_limit_deg), 5.0, 5.0, v, v)


def _fly_turn(st: fm.AircraftState, circle: TurnFirst, model: FlyingModel, limits: fm.Limits,
              wind_en: tuple[float, float], dt_s: float, aim: tuple[float, float] | None, max_rad: float,
              max_steps: int, max_m: float, every: int, track: list[tuple[float, float]]) -> tuple[float, int]:
    """Fly ``st`` round ``circle`` (AP_L1_Control's loiter) until its course points within ALIGN_RAD of ``aim``
    (None: never) or it has turned ``max_rad``; every ``every`` steps a point is added to ``track``. Returns
    the metres flown and the steps."""
    length, steps, turned, nu = 0.0, 0, 0.0, 0.0
    while steps < max_steps and length < max_m and turned < max_rad \
            and (aim is None or course_error_rad((st.e_m, st.n_m), st.ve_m_s, st.vn_m_s, aim) > ALIGN_RAD):
        pos, was = (st.e_m, st.n_m), st.heading_rad
        l1 = fm.l1_distance_m(st.groundspeed_m_s, model.navl1_period_s, model.navl1_damping)
        bank, nu = fm.l1_loiter_bank(st, circle.center_xy, circle.radius_m, circle.clockwise, l1,
                                     model.navl1_period_s, model.navl1_damping, nu)
        fm.step(st, fm.Demand(bank_rad=bank, climb_m_s=0.0, airspeed_m_s=model.airspeed_m_s), limits, wind_en, dt_s,
                model.tas_ratio)
        length += math.hypot(st.e_m - pos[0], st.n_m - pos[1])
        turned += abs((st.heading_rad - was + math.pi) % (2 * math.pi) - math.pi)
        steps += 1
        if steps % every == 0:
            track.append((st.e_m, st.n_m))
    return length, steps


def loiter_track(circle: TurnFirst, model: FlyingModel, start_xy: tuple[float, float], start_heading_rad: float, *,
                 turns: float = 1.0, start_roll_rad: float = 0.0, wind_en: tuple[float, float] = (0.0, 0.0),
                 dt_s: float = 0.2) -> np.ndarray:
    """(k, 2) the track of ``turns`` revolutions round ``circle`` from the pose given: where the aircraft goes
    if nothing ends the GUIDED turn (the daemon that would has stopped)."""
    st, limits = _start(model, (float(start_xy[0]), float(start_xy[1])), start_heading_rad, wind_en, start_roll_rad)
    track = [(st.e_m, st.n_m)]
    _fly_turn(st, circle, model, limits, wind_en, dt_s, None, 2 * math.pi * turns, 100_000, math.inf, 1, track)
    return np.array(track)


def predicted_m(prediction: FlownPrediction, first: int, last: int) -> float:
    """Metres flown from taking waypoint ``first`` to taking ``last``."""
    return float(prediction.taken_m[last] - prediction.taken_m[first])


def closest_approach_m(track_xy: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """(n,) the closest each point comes to the polyline ``track_xy`` (a flight's track), in metres."""
    tr = np.asarray(track_xy, dtype=float).reshape(-1, 2)
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    if len(tr) == 0:
        return np.full(len(pts), np.inf)
    if len(tr) == 1:
        return np.hypot(*(pts - tr[0]).T)
    a, ab = tr[:-1], np.diff(tr, axis=0)
    ab2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    out = np.empty(len(pts))
    for i, p in enumerate(pts):  # one point at a time: a long track times many points would not fit
        t = np.clip(((p - a) * ab).sum(axis=1) / ab2, 0.0, 1.0)
        out[i] = float(np.hypot(*(a + ab * t[:, None] - p).T).min())
    return out
