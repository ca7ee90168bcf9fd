"""The decision task: the three avoidance layers over one mission.

- reflex: the moment a sweep shows the heading blocked, Table 1's manoeuvre goes out (a GUIDED
  reposition or altitude change, or surface deflections through RC override);
- tactical: in the same tick an NN reroute (temporary TPs round the obstacle, then the nearest
  remaining TP, on by nearest neighbour to Home) is uploaded, verified and flown in AUTO;
- strategic: the worker process replans the remaining TPs from the last temporary TP with every
  known obstacle; its mission replaces the NN detour if its epoch is still current.

Every situation change bumps the epoch; a newer reroute cancels the older flow (its upload is
superseded and its worker job abandoned), so a stale plan never flies. Nearest neighbour runs on
the event loop on purpose: it takes well under a millisecond and must work when the worker is
down. Everything heavier goes to the worker.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pathguard.aircraft import turn_radius_m
from pathguard.configuration import Config
from pathguard.decision.active_route import Leg, RoutePlan, clip_route, legs_from_route, legs_past, route_blocked
from pathguard.decision.failsafe import LidarFailsafe
from pathguard.decision.mission_owner import MissionOwner
from pathguard.decision.mode_arbiter import ModeArbiter
from pathguard.decision.obstacle_map import ObstacleMap
from pathguard.decision.progress import TourProgress
from pathguard.decision.reflex import Reflex
from pathguard.decision.reroute import (
    Reroute,
    away_side,
    heading_vector,
    layout_axis,
    nearest_reachable,
    plan_reroute,
    side_of,
)
from pathguard.decision.resume import (
    STATE_VERSION,
    mission_identity,
    plan_from_items,
    plan_from_state,
    plan_to_state,
    same_mission,
    visited_before,
)
from pathguard.decision.route_legs import RouteLegs
from pathguard.decision.sightings import Sightings, fan_side, open_side
from pathguard.decision.table import DecisionTable, Row
from pathguard.link.errors import LinkError, MissionError
from pathguard.link.missions import compare_missions
from pathguard.link.state import PlaneMode, VehicleState, mode_name
from pathguard.logs import get_logger
from pathguard.planning import FlownSearch, plan_route, sga_params_from_config
from pathguard.planning.flown import (
    ALIGN_RAD,
    MAX_TURN_RAD,
    FlyingModel,
    TurnFirst,
    course_error_rad,
    loiter_track,
)
from pathguard.planning.flyable import RouteCheck, flown_margin_m
from pathguard.planning.worker import PlanJob, PlannerWorker, WorkerUnavailable
from pathguard.report.events import EventLog
from pathguard.report.stats import percentiles_ms

log = get_logger("decision")

TICK_S = 0.1  # housekeeping period: progress, failsafes, climb recovery, the map's feed
RESUME_TRIES = 3  # failed uploads after a climb before the aircraft is sent home
URGENT_FRACTION = 0.6  # an obstacle this close (fraction of block range) re-triggers even mid-manoeuvre
CLIMB_CLEAR_S = 1.5  # head clear this long, obstacle behind: a climb is over
UPLOAD_RETRY_S = 1.0  # wall seconds between retries of a reroute upload that failed
ADOPT_DOWNLOAD_S = 12.0  # ArduPlane's upload timeout (8 s) and a margin
ROUTE_AHEAD_M = 150.0  # how far along the route in force the map is checked each tick
# ... for obstacles whose edge is further off than the head's block distance by this much flight: one
# nearer is the head beam's to answer within the second (a new route racing its decision helps neither)
ROUTE_LEAD_S = 1.0
# A side left open (Table 1's nn_side) is flown both ways; the other is taken when its flight stays this much
# further outside the keep-outs: the heuristics' side stands on a near tie.
SIDE_BETTER_M = 2.0
# A turn in force (round its barrier, or while what it turns round is ahead) is reversed only for a side whose
# flight keeps all but this of the safety radius: flown from a bank the other way, two flights that both run
# into keep-outs are not told apart well enough to undo a turn half made (bench avoid seed 3: -4.1 against
# -10.9 m, reversed into the wall it was turning along)
SIDE_REVERSE_M = 2.0
# ... and only where its own flight comes nearer than this to the body of something mapped: the reversal's
# flight is predicted on a map of a broad face still being found, whose unseen part lies across the nose the
# reversal swings back over (bench avoid seed 100 flights 101 and 107, low buildings: turns predicted to pass
# by 12.6 and 7.3 m reversed for sides predicted at 15.6 and 14.9 m, and both collided; tower_before_wall_end's
# turn onto the wall's end, predicted at 1.6 m, is still reversed)
TURN_KEPT_CLEARANCE_M = 5.0
SIDE_FLOWN_TURNS = 4.0  # how far the detour is flown to compare its sides: the turn, and the leg after it
SHORT_ROUTE_S = 1.0  # a route in force that leaves remaining TPs out this long is replaced


@dataclass
class Manoeuvre:
    kind: str  # "turn" or "climb"
    epoch: int
    obstacles: set[int]
    started_s: float
    resume_seq: int | None = None
    clear_since_s: float | None = None
    side: str | None = None
    next_tp: int | None = None  # the TP a turn committed to (index into the mission's TPs)
    resume_plan: RoutePlan | None = None  # the plan ``resume_seq`` numbers (a later upload may have replaced it)
    decision: str | None = None  # Table 1's decision it flies


@dataclass
class Latencies:
    reflex: list[float] = field(default_factory=list)
    nn: list[float] = field(default_factory=list)
    sga: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        return {"reading_to_command": percentiles_ms(self.reflex), "reading_to_nn_accepted": percentiles_ms(self.nn),
                "reading_to_sga_active": percentiles_ms(self.sga)}


def _reversed_is_file_order(order: list[int]) -> bool:
    """Does the reversed tour put the TPs closer to the order they have in the mission file?"""
    tps = order[1:]
    forward = sum(a < b for a, b in itertools.pairwise(tps))
    return forward < len(tps) - 1 - forward


def _roll_rad(s: VehicleState) -> float:
    """The bank the aircraft is in (level when unknown): a flight checked from its pose starts in it, so a turn
    already rolled in has its second's head start on one the other way."""
    return math.radians(s.roll_deg) if math.isfinite(s.roll_deg) else 0.0


def _course_ccw_rad(s: VehicleState, course: np.ndarray | None) -> float:
    """The track's direction, CCW from east: the course over the ground, else the heading."""
    return math.atan2(course[1], course[0]) if course is not None else math.radians(90.0 - s.heading_deg)


class DecisionTask:
    """Flies one mission (Home + TPs in local ENU) and avoids what the sweep reader sees."""

    def __init__(self, cfg: Config, vehicle: Any, reader: Any, worker: PlannerWorker, events: EventLog,
                 tps_xy: np.ndarray, labels: list[str], *, reading_clock: Callable[[], float] = time.monotonic,
                 speedup: float = 1.0, autostart: bool = True, flying: FlyingModel | None = None) -> None:
        self._cfg = cfg
        self.flying = flying  # how the aircraft flies its mission: the tour planned before takeoff is priced by it
        self._wind_en: tuple[float, float] | None = None  # the last level snapshot's wind (``_wind``)
        self.vehicle = vehicle
        self.reader = reader
        self.worker = worker
        self.events = events
        self.tps_xy = np.asarray(tps_xy, dtype=float)
        self.labels = list(labels)
        self.reading_clock = reading_clock
        self.speedup = speedup
        self.autostart = autostart
        self.table = DecisionTable(cfg.avoidance.table)
        self.obstacles = ObstacleMap(ttl_s=cfg.avoidance.obstacle_ttl_s)
        self.legs = RouteLegs(cfg, self.tps_xy, self.obstacles, events, self.labels)
        self.mission = MissionOwner(cfg, vehicle, events)  # the only one that changes the mission on board
        self.lidar_failsafe = LidarFailsafe(cfg, self.mission, vehicle, events, reading_clock)
        self.initial_plan: RoutePlan | None = None
        self.replanned: list[RoutePlan] = []
        self.temporary_xy: list[tuple[float, float]] = []
        self.progress = TourProgress(self.labels, events)
        self.arbiter = ModeArbiter(self.mission, vehicle, events, lambda: self.progress.remaining, self._take_over)
        self.manoeuvre: Manoeuvre | None = None
        self.latency = Latencies()
        self.reflex = Reflex(cfg, vehicle, self.mission, self.latency.reflex)
        self.reroutes = 0
        self.replans = 0
        self._flow: asyncio.Task | None = None
        self._answered: set[int] = set()  # obstacles a reroute or climb has already been flown for
        self._route_told: set[int] = set()  # obstacles found on the route in force (once each)
        self._detour_told: set[int] = set()  # obstacles found on the path of a turn in force (once each)
        self._short_told: RoutePlan | None = None  # the last plan found to leave TPs out (once each)
        self._short_since: float | None = None  # reading-clock time the plan in force was first seen short
        self._resume_failures = 0  # uploads in a row that failed to put a verified mission back after a climb
        self.worker_hang_s = 0.0  # fault injection: the next replan makes the worker hang this long
        self.worker_slow_s = 0.0  # fault injection: the next replan answers no sooner than this
        self._untold: list[tuple[str, dict[str, Any]]] = []  # events held back until the reflex is out
        self.sightings = Sightings(cfg.lidar, self.obstacles, events, self._open_epoch,
                                   lambda kind, fields: self._untold.append((kind, fields)))
        self.adopted: str | None = None  # how a flight in progress was taken over at start-up
        # Writes snapshot() at once (the daemon's flight-state store; None: not kept): before a
        # reflex, so a restart an instant later knows the obstacle it turned for.
        self.persist_now: Callable[[dict[str, Any]], Any] | None = None
        # The turn flown now, as a restart that finds the aircraft in its GUIDED detour flies it on:
        # {"epoch", "temporary": [[x, y], ...], "next_tp", "side"}.
        self._detour: dict[str, Any] | None = None
        self._mission_id = mission_identity(self.tps_xy, self.labels)  # names this mission in the state

    @property
    def cfg(self) -> Config:
        return self._cfg

    @cfg.setter
    def cfg(self, cfg: Config) -> None:
        """A reloaded config (SIGHUP) reaches every part: the failsafe's action and raise are live settings."""
        self._cfg = self.mission.cfg = self.lidar_failsafe.cfg = self.reflex.cfg = self.legs.cfg = cfg

    # The mission owner's state, under the names the decision layers use.
    plan = property(lambda self: self.mission.plan, lambda self, v: setattr(self.mission, "plan", v))
    epoch = property(lambda self: self.mission.epoch, lambda self, v: setattr(self.mission, "epoch", v))
    failsafe = property(lambda self: self.lidar_failsafe.action,
                        lambda self, v: setattr(self.lidar_failsafe, "action", v))
    failsafes = property(lambda self: self.lidar_failsafe.count)
    # The tour's progress and the mode arbiter's verdict, under the names the service and reports read.
    visited = property(lambda self: self.progress.visited, lambda self, v: setattr(self.progress, "visited", v))
    home_reached = property(lambda self: self.progress.home_reached)
    completed = property(lambda self: self.progress.completed)
    standing_down = property(lambda self: self.arbiter.standing_down)

    # ------------------------------------------------------------------ geometry helpers
    @property
    def remaining(self) -> list[int]:
        return self.progress.remaining

    def _position(self, s: VehicleState) -> np.ndarray:
        return np.array([s.e_m, s.n_m], dtype=float)

    # ------------------------------------------------------------------ start-up
    async def start_mission(self) -> None:
        """Plan the tour from Home in the worker, upload and verify it, and (if asked) fly it."""
        points = np.vstack([np.zeros((1, 2)), self.tps_xy])
        budget = self.cfg.planner.flown_search_s
        flown = FlownSearch(self.flying, self.cfg.mission.acceptance_radius_m, budget, self.cfg.planner.passed_cost_m,
                            self.cfg.planner.accept_max_m) if self.flying is not None and budget > 0 else None
        job = PlanJob(epoch=self.epoch, points=[tuple(p) for p in points.tolist()], start=0, end=None, closed=True,
                      obstacles=[], deadline_s=self.cfg.planner.deadline_s,
                      algorithm=self.cfg.planner.algorithm, seed=self.cfg.planner.seed,
                      params=sga_params_from_config(self.cfg.planner), flown=flown)
        moves, accept = 0, None
        try:
            result = await self.worker.plan(job)
            if not result.ok:
                raise WorkerUnavailable(result.error)
            order, waypoints, index = result.order, np.array(result.waypoints_xy), np.array(result.point_index)
            length_m, source, moves = result.length_m, self.cfg.planner.algorithm, result.flown_moves
            if result.accept_m is not None and result.accept_m != self.cfg.mission.acceptance_radius_m:
                accept = float(result.accept_m)
        except WorkerUnavailable as exc:
            # NN is instant: a broken worker must not keep the aircraft on the ground.
            log.warning("initial_plan_fallback", error=str(exc))
            route = plan_route(points, start=0, closed=True, algorithm="nn")
            order, waypoints, index = route.order, route.waypoints_xy, route.point_index
            length_m, source = route.length_m, "nn"
        if not moves and _reversed_is_file_order(order):
            # A closed polyline tour and its reverse are equally long: fly the one that keeps the file's order
            # (not one improved for its flight: flown the other way round, its turns are not the same).
            order, waypoints, index = [order[0], *order[:0:-1]], waypoints[::-1], index[::-1]
        tp_of_point = {i + 1: i for i in range(len(self.tps_xy))}
        # The TPs flown at the acceptance radius the flight search chose; every later route at the mission's.
        legs = [replace(leg, accept_m=accept) if leg.role == "tp" else leg
                for leg in legs_from_route(waypoints[1:-1], index[1:-1], tp_of_point)]
        plan = RoutePlan(self.epoch, "initial", tuple(self.mission.framed(
            legs, takeoff=self.cfg.mission.takeoff, takeoff_heading_deg=self.vehicle.state.heading_deg)))
        self.events.emit("plan", source="initial", algorithm=source, order=[self.labels[i - 1] for i in order[1:]],
                         length_m=round(float(length_m), 1), flown_moves=moves,
                         accept_m=accept if accept is not None else self.cfg.mission.acceptance_radius_m)
        if not await self.mission.activate(plan, takeoff=self.cfg.mission.takeoff):
            # Nothing verified is in force: no "ready", no AUTO; the service fails and is restarted.
            last = self.events.of_kind("upload")[-1:] or [{}]
            raise MissionError(f"start_mission(): the mission could not be verified on the autopilot "
                               f"(last upload: {last[0].get('outcome', 'none')})")
        self.initial_plan = plan
        if self.autostart:
            await self.mission.start(1)
            self.events.emit("mission_started", items=len(plan.legs) + 1)

    # ------------------------------------------------------------------ a restart in flight
    def snapshot(self) -> dict[str, Any]:
        """What a restart needs to carry on (persisted by the daemon, see service/flight_state.py)."""
        return {"version": STATE_VERSION, "mission": self._mission_id, "epoch": self.epoch,
                "visited": list(self.visited), "completed": self.completed.is_set(),
                "failsafe": self.failsafe, "plan": plan_to_state(self.plan),
                "uploading": plan_to_state(self.mission.uploading if self.mission.uploading is not self.plan
                                           else None),
                "obstacles": [o.as_dict() for o in self.obstacles.obstacles],
                "reroutes": self.reroutes, "replans": self.replans, "detour": self._detour}

    def _persist(self) -> None:
        """The state on disk now: before a reflex, so a restart an instant later knows what it turned for."""
        if self.persist_now is not None:
            self.persist_now(self.snapshot())

    async def adopt(self, state: dict[str, Any] | None) -> None:
        """Take over the flight in progress without uploading, arming or taking off: the mission on
        board is matched with the persisted plans (or read back into legs), visited TPs and obstacles
        are restored, and the flight carries on from MISSION_CURRENT. A mission that is neither ours
        nor readable as a route (a restart mid-upload leaves it half-written), or a GUIDED detour in
        progress, gets a fresh route from where the aircraft is, round every known obstacle."""
        unused = None if not state else (
            f"version {state.get('version')!r}, expected {STATE_VERSION}" if state.get("version") != STATE_VERSION
            else "that flight completed" if state.get("completed")
            else "another mission or Home" if not same_mission(state.get("mission"), self.tps_xy, self.labels)
            else None)
        if unused is not None:
            log.warning("flight_state_unused", reason=unused)
        state = state if state and unused is None else {}
        items = await self._download_on_board()
        s = self.vehicle.state
        self.epoch = int(state.get("epoch", 0)) + 1
        self.visited = [int(i) for i in state.get("visited", []) if 0 <= int(i) < len(self.tps_xy)]
        self.reroutes, self.replans = int(state.get("reroutes", 0)), int(state.get("replans", 0))
        restored = self.obstacles.restore(state.get("obstacles", []), self.reading_clock())
        self._answered = {o.id for o in restored}
        self.sightings.told = {o.id for o in restored}
        self.failsafe = state.get("failsafe")
        plan, how = None, "no_state"
        for key in ("plan", "uploading"):
            candidate = plan_from_state(state.get(key))
            if candidate is not None:
                takeoff = bool(candidate.legs) and candidate.legs[0].role == "takeoff"
                if not compare_missions(self.mission.items(list(candidate.legs), takeoff=takeoff), items):
                    plan, how = replace(candidate, epoch=self.epoch), f"state_{key}"
                    break
        if plan is None and not state and len(items) > 1:
            plan = plan_from_items(items, self.vehicle.frame, self.tps_xy, self.cfg.mission.cruise_alt_m, self.epoch)
        self.vehicle.adopt_mission(items)
        if plan is not None:
            self.plan = self.initial_plan = plan
            for tp in visited_before(plan, s.mission_current):
                if tp not in self.visited:
                    self.visited.append(tp)
        self.mission.commanded_mode = s.custom_mode
        if s.custom_mode == PlaneMode.AUTO and s.mission_current:
            self.mission.auto_seq = s.mission_current
        blocked = plan is not None and route_blocked(
            np.vstack([self._position(s), plan.route_xy(s.mission_current or 1)]),
            [(o.x_m, o.y_m, o.radius_m) for o in self.obstacles.obstacles])
        self.adopted = how if plan is not None else "unknown_mission"
        self.events.emit("adopted", how=self.adopted, items=len(items), mission_current=s.mission_current,
                         mode=mode_name(s.custom_mode), visited=[self.labels[i] for i in self.visited],
                         obstacles=len(restored), failsafe=self.failsafe)
        if self.arbiter.adopt(s.custom_mode):
            return  # a pilot flies: pathguard waits for AUTO, as after any takeover
        if s.custom_mode == PlaneMode.GUIDED and self._detour_in_force(state):
            self._detour = {**state["detour"], "epoch": self.epoch}  # still the turn in force, should this run die too
            await self._resume_route("adopted GUIDED turn", self._detour_flown_on(state["detour"]))
        elif plan is None or blocked or s.custom_mode == PlaneMode.GUIDED:
            await self._resume_route("adopted " + ("GUIDED detour" if s.custom_mode == PlaneMode.GUIDED
                                                   else "route blocked" if blocked else "unknown mission"))
        elif s.custom_mode == PlaneMode.LOITER and self.remaining and self.failsafe is None:
            await self.mission.resume_auto(self.mission.auto_seq or s.mission_current or 1)
        elif s.custom_mode == PlaneMode.AUTO:
            # The item flown now, as the adopted mission stores it: an upload the previous process
            # finished but did not follow with its MISSION_SET_CURRENT leaves the autopilot on the
            # leg it began under the old mission (at the old altitude, say).
            await self.mission.keep_place(plan, plan)

    async def _download_on_board(self) -> list[Any]:
        """The mission on board. An upload cut off by the restart keeps ArduPlane receiving, and
        refusing downloads, until its 8 s upload timeout: asked again until ADOPT_DOWNLOAD_S."""
        deadline = time.monotonic() + ADOPT_DOWNLOAD_S
        while True:
            try:
                return await self.vehicle.download_mission()
            except LinkError as exc:
                if time.monotonic() >= deadline:
                    raise
                log.warning("adopt_download_retry", error=str(exc))
                await asyncio.sleep(0.5)

    def _detour_in_force(self, state: dict[str, Any]) -> bool:
        """Was the previous process's last act a turn (its detour persisted in its newest epoch) toward
        a TP still to visit?"""
        detour = state.get("detour")
        return bool(detour) and detour.get("epoch") == state.get("epoch") and detour.get("next_tp") in self.remaining

    def _detour_flown_on(self, detour: dict[str, Any]) -> list[Leg]:
        """The persisted turn's legs from here: its temporary TPs still ahead (one behind is not flown
        back to), the TP it committed to, then nearest neighbour to Home round every known obstacle,
        as the previous process's NN reroute would have flown it."""
        s = self.vehicle.state
        pos, remaining = self._position(s), self.remaining
        ahead = [p for p in np.asarray(detour["temporary"], dtype=float).reshape(-1, 2)
                 if float((p - pos) @ heading_vector(s.heading_deg)) > 0.0]
        rr = Reroute(detour["side"], np.array(ahead) if ahead else pos[None, :], remaining.index(detour["next_tp"]))
        legs = self.legs.detour(rr, remaining) if ahead else self.legs.hop(pos, detour["next_tp"])
        return self.legs.nn_on(rr, remaining, legs)

    async def _resume_route(self, reason: str, legs: list[Leg] | None = None) -> None:
        """Nearest neighbour from where the aircraft is over the remaining TPs to Home, round every
        known obstacle (or ``legs``): uploaded, verified and flown from its first item (retried by the tick)."""
        s = self.vehicle.state
        remaining = self.remaining
        if legs is None:
            legs = self.legs.nn_from(self._position(s), remaining)
        plan = self._resume_plan(legs)
        self.events.emit("resume_route", reason=reason, order=[self.labels[leg.tp] for leg in legs if leg.role == "tp"],
                         detour=any(leg.role == "temp" for leg in legs))
        if await self.mission.activate(plan):
            if s.custom_mode == PlaneMode.GUIDED and legs:  # a GUIDED turn flown on: AUTO once it points on
                await self._hold_turn(np.asarray(legs[0].xy[:2]), self._turn_radius(s))
            await self.mission.resume_auto(1)
            self.events.emit("plan_active", source="resume", epoch=plan.epoch, retried=False)
            await self._fly_checked(plan, remaining, legs)
        else:
            self.mission.pending, self.mission.pending_try_t = (plan, 1), time.monotonic()

    def _resume_plan(self, legs: list[Leg]) -> RoutePlan:
        """``legs`` as a resume mission of this epoch: raised while the LIDAR failsafe flies on raised."""
        alt = None
        if self.failsafe == "continue_raised":  # the sensor is still out: the route stays raised
            alt = self.lidar_failsafe.raised_alt_m
            legs = [replace(leg, alt_m=alt) for leg in legs]
        return RoutePlan(self.epoch, "resume", tuple(self.mission.framed(legs, takeoff=False, home_alt_m=alt)))

    async def _fly_checked(self, plan: RoutePlan, remaining: list[int], legs: list[Leg]) -> None:
        """The resume route ``plan`` (``legs`` from where the aircraft was) flown through the aircraft's
        guidance in the worker: where its turns carry it into a keep-out, the same route, in the same
        order, with guide points replaces it (``planning.flyable``)."""
        s = self.vehicle.state
        check = self._flight_check(s, [])
        if not check or not legs:
            return
        points = self.legs.given_points(self._position(s), legs)
        job = PlanJob(epoch=plan.epoch, points=[tuple(p) for p in points.tolist()], start=0, end=len(points) - 1,
                      closed=False, obstacles=self.legs.circles(points), deadline_s=self.cfg.planner.deadline_s,
                      algorithm="given", **check)
        try:
            result = await self.worker.plan(job)
        except WorkerUnavailable as exc:
            self.events.emit("worker_failed", epoch=plan.epoch, error=str(exc), restarts=self.worker.restarts,
                             attempt=1)
            return
        if not result.ok or not result.guides or plan.epoch != self.epoch or self.plan is not plan \
                or self.remaining != remaining:
            return
        checked = self._resume_plan(self.legs.given_legs(np.array(result.waypoints_xy), np.array(result.point_index),
                                                         legs))
        self.events.emit("route_checked", epoch=plan.epoch, **self._checked(result))
        if await self.mission.activate(checked) and self.plan is checked:
            await self.mission.resume_auto(1)
            self.events.emit("plan_active", source="resume_checked", epoch=plan.epoch, retried=False)

    # ------------------------------------------------------------------ the loops
    @staticmethod
    def _still_wanted() -> None:
        """Python 3.11's ``wait_for`` can swallow a cancellation that lands as its inner await completes
        (fixed in 3.12): a loop that went on would hold its TaskGroup, and so the daemon's stop, forever."""
        task = asyncio.current_task()
        if task is not None and task.cancelling():
            raise asyncio.CancelledError

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._sweep_loop(), name="decision-sweep")
            tg.create_task(self._state_loop(), name="decision-state")
            tg.create_task(self._tick_loop(), name="decision-tick")

    async def _sweep_loop(self) -> None:
        seq = self.reader.sweep.seq
        while not self.completed.is_set():
            sweep = await self.reader.changed(seq, bits_only=True)  # a change during on_sweep is not missed
            seq = sweep.seq
            try:
                await self.on_sweep(sweep)
            except Exception as exc:  # one bad decision must not end the avoidance loop
                log.exception("decision_error", error=str(exc))
                self.events.emit("error", where="on_sweep", error=str(exc))
            self._still_wanted()

    async def _state_loop(self) -> None:
        async for s in self.vehicle.states():
            try:
                self.on_state(s)
            except Exception as exc:  # as in the other loops: progress and the pilot watch go on with the next state
                log.exception("state_error", error=str(exc))
                self.events.emit("error", where="on_state", error=str(exc))
            if self.completed.is_set():
                return
            self._still_wanted()

    async def _tick_loop(self) -> None:
        while not self.completed.is_set():
            await asyncio.sleep(TICK_S / max(1.0, self.speedup))
            try:
                await self.on_tick()
            except Exception as exc:
                log.exception("tick_error", error=str(exc))
                self.events.emit("error", where="on_tick", error=str(exc))
            self._still_wanted()

    # ------------------------------------------------------------------ progress and pilot
    def on_state(self, s: VehicleState) -> None:
        if s.custom_mode == PlaneMode.AUTO and s.mission_current:
            self.mission.auto_seq = s.mission_current
        reached = self.progress.on_item_reached(s, self.plan)
        m = self.manoeuvre
        if reached is not None and m is not None and m.kind == "turn" \
                and not any(leg.role == "temp" for leg in self.plan.legs[s.last_item_reached:]):
            self.manoeuvre = None  # past the obstacle: the next sighting is a new situation
            self.events.emit("manoeuvre_done", manoeuvre="turn", epoch=m.epoch)
        self.progress.infer(s, self.plan)
        self.arbiter.on_state(s)
        self.progress.check_home(s)

    def _take_over(self) -> None:
        """Control left pathguard (a pilot, an autopilot reboot): the flow and manoeuvre in force end."""
        self._cancel_flow()
        self.manoeuvre = None

    # ------------------------------------------------------------------ reflex + tactical + strategic
    def _open_epoch(self) -> int:
        self.epoch += 1
        return self.epoch

    def _tell(self) -> None:
        """Emit the events held back while a reflex was due (writing them costs ~0.2 ms each)."""
        untold, self._untold = self._untold, []
        for kind, fields in untold:
            self.events.emit(kind, **fields)

    async def on_sweep(self, sweep: Any) -> None:
        s = self.vehicle.state
        if not sweep["head"].blocked or not self.arbiter.flying(s):
            return
        started = False
        try:
            started = self._decide(sweep, s)
        finally:
            if not started:
                self._tell()  # no reflex on its way: nothing to wait for

    def _decide(self, sweep: Any, s: VehicleState) -> bool:
        """Start a reroute (or climb) flow for this sweep if it needs one; True if it did."""
        ids = self.sightings.localize(sweep, s, self.reading_clock())
        row = self.table.decide(sweep.blocked)
        urgent = ((sweep["head"].range_m or math.inf) < URGENT_FRACTION * self.cfg.lidar.block_range_m
                  and self._route_hits_obstacles(s, ids))
        m = self.manoeuvre
        if m is not None and ids <= m.obstacles and not urgent:
            return False  # the manoeuvre in force already answers this obstacle
        if m is not None and m.kind == "climb" and row.decision == m.decision and not urgent \
                and self.sightings.head_obstacle in m.obstacles:
            # Climbing over what the head still sees, the side beams meet more of what flanks it (a wall's
            # next links): the climb answers those too, rather than starting again (how soon they are told
            # depends on how the sweeps fall, and a second climb flow is the same climb).
            m.obstacles |= ids
            m.epoch = self.epoch
            return False
        if self.manoeuvre is None and not ids - self._answered and not urgent:
            route = np.vstack([self._position(s), self.plan.route_xy(s.mission_current or 1)])
            circles = self.legs.circles(self.legs.aims())
            if not route_blocked(route, circles, margin_m=self.cfg.avoidance.safety_radius_m):
                return False  # the route in force already passes it
        self._start_flow(row, ids, sweep, s)
        return True

    def _start_flow(self, row: Row, ids: set[int], sweep: Any, s: VehicleState, *, side: str | None = None,
                    **why: Any) -> None:
        self.epoch += 1
        if self._flow is not None and not self._flow.done():
            self._tell()  # cancelling the older flow logs events of its own: what caused that comes first
        self._cancel_flow()
        self._untold.append(("decision", {
            "epoch": self.epoch, "bits": row.bits, "case": row.case, "decision": row.decision, "nn_side": row.nn_side,
            "head_range_m": round(sweep["head"].range_m or -1, 2), "aileron_deg": row.surfaces.aileron_deg,
            "elevator_deg": row.surfaces.elevator_deg, "rudder_deg": row.surfaces.rudder_deg,
            "throttle_pct": row.surfaces.throttle_pct, **why}))
        self._launch(self._reroute_flow(self.epoch, row, ids, sweep, s, side))

    def _launch(self, flow: Any) -> None:
        """``flow`` becomes the reroute flow in force (the older one is cancelled by the caller)."""
        self._flow = asyncio.create_task(flow, name="reroute")
        self._flow.add_done_callback(self._flow_done)

    def _barrier(self, ids: set[int]) -> dict[int, Any]:
        """The mapped obstacles joined to ``ids`` with no gap the aircraft could fly through (2 safety radii):
        one barrier, a wall or a building mapped as a chain of circles."""
        safety = self.cfg.avoidance.safety_radius_m
        others = list(self.obstacles.obstacles)
        group = {o.id: o for o in others if o.id in ids}
        frontier = list(group.values())
        while frontier:
            a = frontier.pop()
            for b in others:
                gap = math.hypot(a.x_m - b.x_m, a.y_m - b.y_m) - a.radius_m - b.radius_m
                if b.id not in group and gap < 2 * safety:
                    group[b.id] = b
                    frontier.append(b)
        return group

    def _barrier_end(self, obstacle: Any, pos: np.ndarray, side: str) -> tuple[float, float, float]:
        """The circle (x, y, radius + safety) a detour on ``side`` must pass: the obstacle's own, or where
        known obstacles join it with no gap the aircraft could fly through (2 safety radii, a wall mapped
        as a chain of circles), the last one of the chain on that side, so the wall is passed at its end
        rather than by weaving along it from link to link."""
        safety = self.cfg.avoidance.safety_radius_m
        group = self._barrier({obstacle.id})
        axis = np.array([obstacle.x_m, obstacle.y_m]) - pos
        axis /= max(1e-9, float(np.hypot(*axis)))
        right = np.array([axis[1], -axis[0]])
        sign = 1.0 if side == "right" else -1.0
        end = max(group.values(), key=lambda o: sign * float((np.array([o.x_m, o.y_m]) - pos) @ right) + o.radius_m)
        return (end.x_m, end.y_m, end.radius_m + safety)

    def _check_track(self, s: VehicleState, now: float, flying: bool) -> None:
        """A mapped obstacle on the track ahead, inside the head's block distance, that no manoeuvre
        answers and the head beam has not blocked on (a crosswind's crab, a side beam's sighting): the
        same decision as a blocked head, Table 1 with the head bit set."""
        course = self.sightings.course(s, now) if flying and math.isfinite(s.e_m) else None
        if course is None or self.manoeuvre is not None or (self._flow is not None and not self._flow.done()):
            return
        found = self.sightings.on_track(s, course, self.reader.threshold_m("head"), self._answered)
        if found is None:
            return
        obstacle, edge_m = found
        sweep = self.reader.sweep
        self._start_flow(self.table.decide({**sweep.blocked, "head": True}), {obstacle.id}, sweep, s,
                         trigger="track", obstacle=obstacle.id, along_m=round(edge_m, 1))
        self._tell()

    def _check_detour(self, s: VehicleState, flying: bool) -> None:
        """A turn in force whose path ahead (its temporary TPs, the TP it committed to) runs into an obstacle
        mapped since the turn began (a wall's next link, seen by a side beam as the turn swings along the
        face, or the up beam: a tall face it meets before the head does): the turn is planned again at once
        round what is known now, rather than when the nose meets it (turning, the head beam points anywhere
        but along the path); on the same side while that is the same turn (``_same_turn``)."""
        m = self.manoeuvre
        if not flying or m is None or m.kind != "turn" or not math.isfinite(s.e_m):
            return
        route = self._route_flown(s)
        if route is None:
            return
        route = clip_route(route, ROUTE_AHEAD_M)
        safety = self.cfg.avoidance.safety_radius_m
        hit = [o for o in self.obstacles.obstacles if o.id not in m.obstacles and o.id not in self._detour_told
               and route_blocked(route, [(o.x_m, o.y_m, o.radius_m + safety)])]
        if not hit:
            return
        edge_m, obstacle = min(((o.surface_distance(s.e_m, s.n_m), o) for o in hit), key=lambda pair: pair[0])
        self._detour_told.add(obstacle.id)
        self.sightings.head_obstacle = obstacle.id
        # told now (as the track check tells what it finds): the head's sighting of it later is no news
        self.sightings.tell(obstacle, self.sightings.mapped_by(obstacle.id), edge_m, trigger="detour")
        sweep = self.reader.sweep
        self._start_flow(self.table.decide({**sweep.blocked, "head": True}), m.obstacles | {obstacle.id}, sweep, s,
                         side=m.side if self._same_turn(m, obstacle, s) else None, trigger="detour",
                         obstacle=obstacle.id, along_m=round(edge_m, 1))
        self._tell()

    def _same_turn(self, m: Manoeuvre, obstacle: Any, s: VehicleState) -> bool:
        """Does a turn that meets ``obstacle`` keep its side? Yes round more of the same barrier (a wall's next
        link), and while what it turns round is still ahead (the other side would cross it). Once that is
        abeam or behind, a new obstacle is a new situation: its side is chosen as for any other (a wall's end
        met turning toward it is passed round that end, not along its face)."""
        if obstacle.id in self._barrier(m.obstacles):
            return True
        course = self.sightings.course(s, self.reading_clock())
        if course is None:
            return True
        pos = np.array([s.e_m, s.n_m])
        return any(float((np.array([o.x_m, o.y_m]) - pos) @ course) + o.radius_m > 0
                   for o in self.obstacles.obstacles if o.id in m.obstacles)

    def _check_route(self, s: VehicleState, flying: bool) -> None:
        """The route in force, from where the aircraft is over the next ROUTE_AHEAD_M, passes a mapped
        obstacle closer than the safety radius (the map grew: a wall's next link, a face the side beams
        have seen since the route was planned): a new route from here round every known obstacle,
        before the head beam has to find it at its last moment. Each obstacle does this once, while
        its edge is still further off than the head's block distance and ROUTE_LEAD_S of flight."""
        if not flying or self.plan is None or s.custom_mode != PlaneMode.AUTO or not math.isfinite(s.e_m) \
                or (self._flow is not None and not self._flow.done()) or not self.remaining:
            return
        route = clip_route(np.vstack([self._position(s), self.plan.route_xy(s.mission_current or 1)]), ROUTE_AHEAD_M)
        safety = self.cfg.avoidance.safety_radius_m
        speed = s.groundspeed_m_s if math.isfinite(s.groundspeed_m_s) else 0.0
        reach = self.reader.threshold_m("head") + ROUTE_LEAD_S * max(speed, 1.0)
        # Closer in than the head's block distance (and a second of flight), the head beam and Table 1
        # answer (a route planned from here could not turn in time either).
        hit = [o for o in self.obstacles.obstacles if o.id not in self._route_told
               and o.surface_distance(s.e_m, s.n_m) > reach
               and route_blocked(route, [(o.x_m, o.y_m, o.radius_m + safety)])]
        if not hit:
            return
        self._route_told |= {o.id for o in hit}
        self._open_epoch()
        self._cancel_flow()
        self.manoeuvre = None
        self.events.emit("route_blocked", epoch=self.epoch, obstacles=[o.id for o in hit])
        self._launch(self._resume_route("mapped obstacle on the route"))

    def _check_tour_left(self, s: VehicleState, flying: bool) -> None:
        """AUTO on a route that leaves remaining TPs out, with nothing on its way to fill them in (a head
        mission, detour + next TP + Home, whose whole route was lost with the flow a climb cut off): a new
        route from where the aircraft is over every remaining TP, before the mission ends at Home."""
        plan = self.plan
        if not flying or plan is None or plan is self._short_told or s.custom_mode != PlaneMode.AUTO \
                or self.manoeuvre is not None or self.mission.pending is not None or self.failsafe is not None \
                or (self._flow is not None and not self._flow.done()) or not self.remaining or not s.mission_current:
            return
        # from the item before the current one: the TP just taken may not be counted yet (MISSION_CURRENT
        # moves on before its MISSION_ITEM_REACHED is read), and a short plan is acted on once it stays short
        ahead = {leg.tp for leg in plan.legs[max(0, s.mission_current - 2):] if leg.role == "tp"}
        left_out = [tp for tp in self.remaining if tp not in ahead]
        now = self.reading_clock()
        if not left_out:
            self._short_since = None
            return
        self._short_since = self._short_since if self._short_since is not None else now
        if now - self._short_since < SHORT_ROUTE_S:
            return
        self._short_told, self._short_since = plan, None
        self._open_epoch()
        self.events.emit("route_short", epoch=self.epoch, source=plan.source,
                         left_out=[self.labels[tp] for tp in left_out])
        self._launch(self._resume_route("TPs left out of the route in force"))

    def _route_flown(self, s: VehicleState) -> np.ndarray | None:
        """The polyline the aircraft flies from where it is: the route in force from its current item, or a
        reroute of this epoch still being uploaded (its reflex already steers there) from its first."""
        pending = self.mission.pending[0] if self.mission.pending is not None else None
        plan = pending if pending is not None and pending.epoch == self.epoch else self.plan
        if plan is None:
            return None
        first = 1 if plan is pending else (s.mission_current or 1)
        return np.vstack([self._position(s), plan.route_xy(first)])

    def _route_hits_obstacles(self, s: VehicleState, ids: set[int]) -> bool:
        """Does the route in force, from where the aircraft is, run into these obstacles themselves
        (not their safety margin: close in, the aircraft may already be inside that)?"""
        route = self._route_flown(s)
        if route is None:
            return True
        bodies = [(o.x_m, o.y_m, o.radius_m) for o in self.obstacles.obstacles if o.id in ids]
        return route_blocked(route, bodies)

    def _flow_done(self, task: asyncio.Task) -> None:
        """A reroute flow that failed is reported, never silent; its pending plan is retried by the tick."""
        self._tell()  # a flow that ended before its reflex went out still logs what caused it
        if not task.cancelled() and task.exception() is not None:
            exc = task.exception()
            log.error("reroute_failed", error=repr(exc), exc_info=exc)
            last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
            where = f"{Path(last[0].filename).name}:{last[0].lineno} {last[0].name}" if last else ""
            self.events.emit("reroute_failed", epoch=self.epoch, error=f"{type(exc).__name__}: {exc}", where=where)

    def _cancel_flow(self) -> None:
        if self._flow is not None and not self._flow.done():
            self._flow.cancel()
        self.mission.pending = None
        self.worker.supersede(self.epoch)

    def _reading_age_s(self, sweep: Any) -> float:
        """Wall seconds since the reading that caused ``sweep``, or since it was made when no reading did (a
        health or timer update: ``reading_t`` None, and the head may still be blocked in it)."""
        cause = sweep.reading_t if sweep.reading_t is not None else sweep.t
        return max(0.0, (self.reading_clock() - cause) / max(1e-9, self.speedup))

    async def _reroute_flow(self, epoch: int, row: Row, ids: set[int], sweep: Any, s: VehicleState,
                            keep_side: str | None = None) -> None:
        t_reading = time.monotonic() - self._reading_age_s(sweep)
        new = not ids <= self._answered
        self._answered = self._answered | ids
        if row.decision in ("climb", "sharp_climb"):
            if new:
                self._persist()
            await self._climb(epoch, row, ids, sweep, s, t_reading)
            return
        # The detour is round what blocks the heading; a side beam's obstacle (a wall beside) is only kept out.
        seen = [o for o in self.obstacles.obstacles if o.id in ids]
        obstacle = next((o for o in seen if o.id == self.sightings.head_obstacle), None) or max(
            seen, key=lambda o: o.n_hits, default=None)
        if obstacle is None:
            return
        remaining = self.remaining
        previous = self._turn_in_force()
        rr, flown, circle = self._plan_detour(row, ids, sweep, s, obstacle, remaining, keep_side)
        if keep_side is None or previous is None:
            # The detour trigger plans the turn in force again (what the side beams mapped since): the same
            # reroute, counted once whether or not its first route was up before the map grew.
            self.reroutes += 1
        self.manoeuvre = Manoeuvre("turn", epoch, set(ids), self.reading_clock(), side=rr.side,
                                   next_tp=remaining[rr.next_tp] if remaining else None)
        self.temporary_xy.extend(map(tuple, rr.temporary_xy.tolist()))
        self._detour = {"epoch": epoch, "temporary": [[round(v, 2) for v in p] for p in rr.temporary_xy.tolist()],
                        "next_tp": self.manoeuvre.next_tp, "side": rr.side}
        self._persist()
        # Reflex: Table 1's manoeuvre goes on the wire first; the NN route is built while it flies.
        reflex: asyncio.Task | None = None
        worker_job = None
        try:
            reflex = await self.reflex.start(row, rr.temporary_xy[0], s.alt_rel_m, t_reading, self._tell,
                                             circle=circle)
            detour = self.legs.detour(rr, remaining)
            await asyncio.sleep(0)  # the loop breathes between the two NN planning steps
            worker_job = asyncio.create_task(self._replan(epoch, rr, remaining, detour, circle)) if remaining else None
            nn_legs = self.legs.nn_on(rr, remaining, detour) if remaining else detour
            nn_plan = RoutePlan(epoch, "nn", tuple(self.mission.framed(nn_legs, takeoff=False)))
            # Until it flies, the NN plan is pending: should this flow fail, the tick retries it.
            self.mission.pending, self.mission.pending_try_t = (nn_plan, 1), time.monotonic()
            try:
                await reflex
            except (LinkError, TimeoutError) as exc:  # the NN route below still takes the aircraft round
                self.events.emit("reflex_failed", epoch=epoch, error=str(exc))
            self.events.emit("reroute", epoch=epoch, side=rr.side, next_tp=self.labels[remaining[rr.next_tp]]
                             if remaining else None, temporary=[[round(v, 1) for v in p] for p in rr.temporary_xy],
                             hard_turn=circle is not None,
                             **({"flown_margin_m": {k: round(v, 1) for k, v in flown.items()}} if flown else {}))
            # Tactical: the NN route's first legs (the detour and the TP it commits to, then Home), a
            # short mission that ArduPlane takes in a few 50 Hz loops, verified and flown in AUTO; the
            # whole route follows (the SGA one, or NN's if the worker has none) with the same first items.
            head = self._head_plan(nn_plan)

            def only_head_flies() -> bool:  # ... and the whole route is still to follow, and no newer flow
                # will give one (an obstacle told since opened an epoch but needed no flow of its own)
                return self.plan is head and head is not nn_plan and self._flow is asyncio.current_task()

            nn_active = await self.mission.activate(head)
            if self._flow is not asyncio.current_task():  # a newer situation's flow flies, not this
                self.events.emit("plan_discarded", source="nn", epoch=epoch, current=self.epoch)
                return
            await self._hold_turn(rr.temporary_xy[0], circle and circle.radius_m)
            if not nn_active and circle is not None:  # no mission to fly yet: circle the temporary TP, not here
                await self.reflex.goto(rr.temporary_xy[0], s.alt_rel_m)
            if nn_active:
                await self.mission.resume_auto(1)
                self.mission.pending = (nn_plan, None) if head is not nn_plan else None
                self.latency.nn.append(time.monotonic() - t_reading)
                self.events.emit("nn_active", epoch=epoch, ms=round((time.monotonic() - t_reading) * 1000, 1),
                                 items=len(head.legs) + 1)
            else:
                # The reflex keeps the aircraft on its GUIDED detour; AUTO waits for a verified mission.
                self.mission.pending_try_t = time.monotonic()
            # Strategic: the SGA route replaces the NN detour if nothing changed meanwhile. A worker slower
            # than its deadline does not keep the short head mission flying: the whole NN route goes first.
            sga = None
            if worker_job is not None:
                wait_s = self.cfg.planner.deadline_s + self.cfg.planner.worker_margin_s
                done, _ = await asyncio.wait({worker_job}, timeout=wait_s)
                if not done and only_head_flies():
                    await self._extend(nn_plan)
                sga = await worker_job
            spliced = False
            if sga is not None and self.remaining != remaining:
                # TPs were reached while it ran (a slow or retried replan; the NN route took the aircraft
                # there). Flown in the replan's own order, its route on from them still stands: it was checked
                # by flying it, and the NN route it replaces never was. Else it would fly back to them: NN stays.
                reached = set(remaining) - set(self.remaining)
                s_now = self.vehicle.state
                tail = legs_past(sga, reached, self._position(s_now), tuple(heading_vector(s_now.heading_deg)))
                spliced = tail is not None
                told = [self.labels[tp] for tp in remaining if tp in reached]
                if spliced:
                    self.events.emit("replan_spliced", epoch=epoch, reached=told, items=len(tail))
                else:
                    self.events.emit("replan_discarded", epoch=epoch, current=self.epoch,
                                     error="TPs reached meanwhile", reached=told)
                sga = tail
            if sga is None and only_head_flies():
                await self._extend(nn_plan)
            if sga is not None and epoch == self.epoch:
                sga_plan = RoutePlan(epoch, "sga", tuple(self.mission.framed(sga, takeoff=False)))
                if await self.mission.activate(sga_plan) and epoch != self.epoch:
                    self.events.emit("plan_discarded", source="sga", epoch=epoch, current=self.epoch)
                elif self.plan is sga_plan:
                    self.mission.pending = None  # the whole NN route is not wanted any more
                    if nn_active and not spliced:  # same first items as the NN route: the item flown now stays
                        await self.mission.keep_place(sga_plan, sga_plan)
                    else:  # past any of its TPs reached during the upload
                        done = [sga_plan.seq_of_tp(tp) or 0 for tp in remaining if tp not in self.remaining]
                        await self.mission.resume_auto(max([0, *done]) + 1)
                    self.replans += 1
                    self.replanned.append(sga_plan)
                    self.latency.sga.append(time.monotonic() - t_reading)
                    self.events.emit("sga_active", epoch=epoch, ms=round((time.monotonic() - t_reading) * 1000, 1))
        finally:
            for job in (reflex, worker_job):
                if job is not None and not job.done():
                    job.cancel()

    def _turn_in_force(self) -> Manoeuvre | None:
        return self.manoeuvre if self.manoeuvre is not None and self.manoeuvre.kind == "turn" else None

    def _plan_detour(self, row: Row, ids: set[int], sweep: Any, s: VehicleState, obstacle: Any,
                     remaining: list[int], keep_side: str | None
                     ) -> tuple[Reroute, dict[str, float], TurnFirst | None]:
        """The NN reroute round ``obstacle`` from where the aircraft is, the flown margin of each side
        flown, and the reflex's circle for the side taken: Table 1's side when a side beam names it, else the
        side whose flight stays further outside every mapped keep-out, the hints (the turn in force, the fan,
        the track, the side beams, the TP to rejoin) deciding a near tie."""
        pos = self._position(s)
        previous = self._turn_in_force()
        remaining_xy = self.legs.aims()[remaining]
        circle = (obstacle.x_m, obstacle.y_m, obstacle.radius_m + self.cfg.avoidance.safety_radius_m)
        side = keep_side or (None if row.nn_side else row.decision)
        joined = previous is not None and ids <= previous.obstacles | self._barrier(previous.obstacles).keys()
        if previous is not None and side in (None, previous.side) and joined:
            # tightening the same turn round the same obstacle, or round more of the barrier it belongs to
            # (a building's next stretch of face, met as the turn swings along it): its side is flown first
            side = previous.side
        # Table 1's side (a side beam blocked) stands; any other is flown both ways, the turn's own first (a
        # tower and a wall's end mapped too near to pass between may still leave a gap the other side flies
        # through: what is flown decides, not what was joined)
        forced = not row.nn_side
        kept = previous is not None and side == previous.side  # the turn in force goes on unless reversed
        # Table 1 leaving the side open: head's fan says where the obstacle comes toward the aircraft, the track
        # whether it passes beside the obstacle's body (then away from it), the side beams which way is open,
        # and NN's TP the rest (the paper's rule; the detour goes round what the fan mapped).
        course = self.sightings.course(s, self.reading_clock()) if math.isfinite(s.e_m) else None
        side = side or fan_side(sweep) or away_side(pos, course, (obstacle.x_m, obstacle.y_m), obstacle.radius_m) \
            or open_side(sweep)
        # the side the detour takes (Table 1's, or toward the TP NN rejoins at, or Home), then its end
        goal_xy = remaining_xy[nearest_reachable(pos, remaining_xy, circle)] if remaining else np.zeros(2)
        circle = self._barrier_end(obstacle, pos, side or side_of(pos, s.heading_deg, goal_xy))
        axis = layout_axis(pos, s.heading_deg, (obstacle.x_m, obstacle.y_m), course)
        face_m = float((np.array([obstacle.x_m, obstacle.y_m]) - pos) @ axis) - obstacle.radius_m \
            - self.cfg.avoidance.safety_radius_m
        rr = plan_reroute(pos, s.heading_deg, circle, remaining_xy, side, self.cfg.avoidance.temp_tp_offset_m,
                          face_m=face_m, course=course)
        flown: dict[str, float] = {}
        heading = _course_ccw_rad(s, course)
        circles: dict[str, TurnFirst | None] = {}

        def circle_of(side: str) -> TurnFirst | None:  # each side's circle flown once (~0.6 ms; the reflex waits)
            if side not in circles:
                circles[side] = self._turn_circle(s, side, heading, sweep)
            return circles[side]

        # What is known decides first: the side whose flight stays further outside every mapped keep-out
        # (further than a safety radius more says nothing); what the beams hint of what is not yet mapped (the
        # fan, the side beams, the track) decides a near tie. A side that stays a safety radius out needs no
        # other flown (the reflex waits on this: ~1.2 ms a side).
        cap = self.cfg.avoidance.safety_radius_m
        if not forced:
            mine = flown[rr.side] = self._detour_margin(rr, remaining_xy, s, course, circle_of(rr.side))
            if mine < cap:
                other = "left" if rr.side == "right" else "right"
                alt = plan_reroute(pos, s.heading_deg, self._barrier_end(obstacle, pos, other), remaining_xy,
                                   other, self.cfg.avoidance.temp_tp_offset_m, face_m=face_m, course=course)
                flown[other] = self._detour_margin(alt, remaining_xy, s, course, circle_of(other))
                reversible = flown[other] >= -SIDE_REVERSE_M and mine + cap < TURN_KEPT_CLEARANCE_M
                if min(flown[other], cap) > mine + SIDE_BETTER_M and (not kept or reversible):
                    rr = alt
        if previous is not None and side == rr.side == previous.side and previous.next_tp in remaining:
            rr = replace(rr, next_tp=remaining.index(previous.next_tp))  # ... and the TP it committed to
        return rr, flown, circle_of(rr.side)

    def _detour_margin(self, rr: Reroute, remaining_xy: np.ndarray, s: VehicleState, course: Any,
                       circle: TurnFirst | None = None) -> float:
        """The detour flown from where the aircraft is, at its speed over the ground, after the reflex's turn on
        ``circle`` (if any), through its temporary TPs toward the TP it rejoins at, over SIDE_FLOWN_TURNS turns
        and the sensor's range: how far outside the keep-outs of everything mapped it stays (negative: inside).
        inf without a model of the flight."""
        if self.flying is None or not math.isfinite(s.e_m):
            return math.inf
        model = self._flying_at(s)
        check = RouteCheck(model, self.cfg.mission.acceptance_radius_m, self.cfg.avoidance.safety_radius_m,
                           start_xy=(float(s.e_m), float(s.n_m)),
                           start_heading_rad=self._air_heading_ccw_rad(s, _course_ccw_rad(s, course)),
                           start_roll_rad=_roll_rad(s), turn_first=circle, wind_en=self._wind(s) or (0.0, 0.0))
        goal = remaining_xy[rr.next_tp] if len(remaining_xy) and rr.next_tp >= 0 else np.zeros(2)
        points = np.vstack([self._position(s), rr.temporary_xy, goal])
        bodies = [(o.x_m, o.y_m, o.radius_m) for o in self.obstacles.obstacles]
        reach = SIDE_FLOWN_TURNS * model.turn_radius_m() + self.cfg.lidar.max_range_m
        return flown_margin_m(points, check, bodies, reach)

    def _turn_circle(self, s: VehicleState, side: str, course_ccw_rad: float, sweep: Any = None) -> TurnFirst | None:
        """The reflex's GUIDED turn toward ``side``: the circle of the tightest bank the aircraft may fly at its
        airspeed, tangent to its course. None (the reposition goes to the temporary TP, L1's gentler turn) with
        surface overrides, nothing known of where the aircraft is, or where circling on it, as the aircraft
        would until a stopped daemon came back, passes anything mapped or any side beam's return closer than
        half the safety radius."""
        radius = self._turn_radius(s)
        if self.cfg.avoidance.actuation == "rc_override" or not math.isfinite(s.e_m) or radius is None:
            return None
        pos = (float(s.e_m), float(s.n_m))
        circle = TurnFirst.beside(pos, course_ccw_rad, side, radius)
        if self.flying is None:
            return circle
        bodies = [(o.x_m, o.y_m, o.radius_m) for o in self.obstacles.obstacles]
        for name, sign in (("left", 1.0), ("right", -1.0)):
            try:
                r = sweep[name].range_m if sweep is not None else None
            except KeyError:  # a sensor without that sector
                r = None
            if r is not None:
                side_x, side_y = -sign * math.sin(course_ccw_rad), sign * math.cos(course_ccw_rad)
                bodies.append((pos[0] + r * side_x, pos[1] + r * side_y, 0.0))
        if not bodies:
            return circle
        track = loiter_track(circle, self._flying_at(s), pos, self._air_heading_ccw_rad(s, course_ccw_rad),
                             start_roll_rad=_roll_rad(s), wind_en=self._wind(s) or (0.0, 0.0))
        b = np.asarray(bodies, dtype=float)
        gap = np.hypot(track[:, None, 0] - b[None, :, 0], track[:, None, 1] - b[None, :, 1]) - b[None, :, 2]
        return circle if float(gap.min()) >= 0.5 * self.cfg.avoidance.safety_radius_m else None

    def _flying_at(self, s: VehicleState) -> FlyingModel:
        """The flight model at the aircraft's airspeed now where the wind is known (``_wind``), else at its speed
        over the ground where that is faster (a tailwind's wider turn, in still air); banking no more than it
        may at its airspeed now (stall prevention reads the airspeed, not the ground)."""
        assert self.flying is not None
        if self._wind(s) is not None:
            now = s.airspeed_m_s if math.isfinite(s.airspeed_m_s) else 0.0
            model = replace(self.flying, airspeed_m_s=max(self.flying.airspeed_m_s, now))
        else:
            ground = s.groundspeed_m_s if math.isfinite(s.groundspeed_m_s) else 0.0
            model = replace(self.flying, airspeed_m_s=max(self.flying.airspeed_m_s, ground / self.flying.tas_ratio))
        aircraft = getattr(self.vehicle, "aircraft", None)
        if aircraft is not None and math.isfinite(s.airspeed_m_s) and s.airspeed_m_s > 0:
            model = replace(model, bank_limit_deg=aircraft.bank_deg(s.airspeed_m_s))
        return model

    def _wind(self, s: VehicleState) -> tuple[float, float] | None:
        """The wind the side flights and route checks fly in: this snapshot's where it is level, else the last
        level one's (a turn's sideslip spoils the estimate); None until one is known."""
        tas = self.flying.tas_ratio if self.flying is not None else 1.0
        wind = s.wind_en(tas)
        if wind is not None:
            self._wind_en = wind
        return self._wind_en

    def _air_heading_ccw_rad(self, s: VehicleState, course_ccw_rad: float) -> float:
        """Where a prediction flown in the wind starts pointing: the nose (the course through the air); in still
        air, or with no heading, ``course_ccw_rad`` (the course over the ground)."""
        if self._wind(s) is not None and math.isfinite(s.heading_deg):
            return math.radians(90.0 - s.heading_deg)
        return course_ccw_rad

    def _turn_radius(self, s: VehicleState) -> float | None:
        """The tightest circle the aircraft may bank for at its airspeed (None: nothing known of it)."""
        aircraft = getattr(self.vehicle, "aircraft", None)  # read from the autopilot: its stall prevention too
        if aircraft is None and self.flying is None:
            return None
        cruise = aircraft.airspeed_cruise_m_s if aircraft is not None else self.flying.airspeed_m_s
        v = max(s.airspeed_m_s if math.isfinite(s.airspeed_m_s) else cruise, 1.0)
        bank = aircraft.bank_deg(v) if aircraft is not None else self.flying.bank_limit_deg
        return max(2.0, turn_radius_m(v, bank))

    async def _hold_turn(self, aim_xy: np.ndarray, radius_m: float | None) -> None:
        """GUIDED's hard turn goes on until the course points at the detour's first temporary TP, the rule the
        side's flight was predicted by: AUTO's L1 would fly the same turn at a fraction of the bank (26 degrees
        at 10 m/s for a point 90 degrees off; ~20 for one 45 degrees off), swinging 12-20 m nearer what it
        turns from. At most the time a turn of MAX_TURN_RAD takes."""
        if radius_m is None:
            return
        s = self.vehicle.state
        v = max(s.groundspeed_m_s if math.isfinite(s.groundspeed_m_s) else 1.0, 1.0)
        aim = (float(aim_xy[0]), float(aim_xy[1]))

        def pointing(s: VehicleState) -> bool:
            if not (math.isfinite(s.e_m) and math.isfinite(s.course_deg)):
                return False
            course = math.radians(s.course_deg)
            return course_error_rad((s.e_m, s.n_m), math.sin(course), math.cos(course), aim) <= ALIGN_RAD

        try:
            await self.vehicle.wait_for(pointing, (MAX_TURN_RAD * radius_m / v + 2.0) / max(1.0, self.speedup),
                                        "the course toward the detour")
        except TimeoutError:
            self.events.emit("turn_hold_timeout", aim=[round(c, 1) for c in aim])

    def _head_plan(self, plan: RoutePlan) -> RoutePlan:
        """``plan`` up to and including its first TP, then Home: the legs that must fly first."""
        first_tp = next((i for i, leg in enumerate(plan.legs) if leg.role == "tp"), None)
        if first_tp is None:
            return plan
        return RoutePlan(plan.epoch, plan.source, tuple(self.mission.framed(list(plan.legs[:first_tp + 1]),
                                                                         takeoff=False)))

    async def _extend(self, plan: RoutePlan) -> None:
        """Replace the short head mission by the whole route it begins (same first items), keeping the
        item being flown current."""
        if await self.mission.activate(plan) and self.plan is plan:
            self.mission.pending = None
            await self.mission.keep_place(plan, plan)

    async def _replan(self, epoch: int, rr: Any, remaining: list[int], detour: list[Leg],
                      circle: TurnFirst | None = None) -> list[Leg] | None:
        """The SGA route over the remaining TPs, from the TP the NN reroute committed to (paper: the
        new route begins at TP 11), run in the worker process. A worker that died or hung has been
        restarted by then: the same situation is asked once more, so the NN detour is not left to
        stand until the next obstacle."""
        points, order = self.legs.from_next_tp(rr, remaining)
        job = PlanJob(epoch=epoch, points=[tuple(p) for p in points.tolist()], start=0, end=len(points) - 1,
                      closed=False, obstacles=self.legs.circles(points), deadline_s=self.cfg.planner.deadline_s,
                      algorithm="sga", seed=self.cfg.planner.seed, params=sga_params_from_config(self.cfg.planner),
                      hang_s=self.worker_hang_s, slow_s=self.worker_slow_s,
                      **self._flight_check(self.vehicle.state, [leg.xy for leg in detour], circle))
        self.worker_hang_s = self.worker_slow_s = 0.0
        for attempt in (1, 2):
            self.events.emit("replan_requested", epoch=epoch, points=len(points), attempt=attempt)
            restarts = self.worker.restarts
            try:
                result = await self.worker.plan(job)
                break
            except asyncio.CancelledError:
                if self.worker.restarts != restarts:  # it failed on this job, and was restarted meanwhile
                    self.events.emit("worker_failed", epoch=epoch, error=self.worker.last_failure,
                                     restarts=self.worker.restarts, attempt=attempt)
                # Superseded: a newer situation's flow replans; the worker stops this job at its next check.
                self.events.emit("replan_cancelled", epoch=epoch, current=self.epoch)
                raise
            except WorkerUnavailable as exc:
                self.events.emit("worker_failed", epoch=epoch, error=str(exc), restarts=self.worker.restarts,
                                 attempt=attempt)
                job = replace(job, hang_s=0.0, slow_s=0.0)
        else:
            return None
        if not result.ok or result.epoch != self.epoch:
            self.events.emit("replan_discarded", epoch=result.epoch, current=self.epoch, error=result.error)
            return None
        self.events.emit("replan", epoch=epoch, ms=round(result.ms, 1), length_m=round(result.length_m, 1),
                         order=[self.labels[order[i]] for i in result.order[:-1]], **self._checked(result))
        legs = self.legs.of_route(np.array(result.waypoints_xy), np.array(result.point_index), order)
        return detour + legs

    def _flight_check(self, s: VehicleState, lead: list[tuple[float, float]],
                      circle: TurnFirst | None = None) -> dict[str, Any]:
        """A worker job's ``check`` and ``bodies``: its route flown from where the aircraft is, after ``lead``
        (the detour already flying), to its end (a hairpin beside an obstacle may be its last turn), past every
        mapped obstacle by the safety radius and never with the nose on one inside the head's block distance
        (the reflex would break off the route there). None without a model of the aircraft's flight or anything
        mapped."""
        if self.flying is None or not self.obstacles.obstacles or not math.isfinite(s.e_m):
            return {}
        check = RouteCheck(self.flying, self.cfg.mission.acceptance_radius_m, self.cfg.avoidance.safety_radius_m,
                           start_xy=(float(s.e_m), float(s.n_m)), start_heading_rad=math.radians(90.0 - s.heading_deg),
                           start_roll_rad=_roll_rad(s), lead_xy=tuple(tuple(map(float, p)) for p in lead),
                           horizon_m=math.inf, sight_m=self.reader.threshold_m("head"), turn_first=circle,
                           wind_en=self._wind(s) or (0.0, 0.0))
        return {"check": check, "bodies": [(o.x_m, o.y_m, o.radius_m) for o in self.obstacles.obstacles]}

    @staticmethod
    def _checked(result: Any) -> dict[str, Any]:
        """What the flight check of a worker's route found, for its event."""
        if result.flown_clearance_m is None:
            return {}
        margin = result.flown_clearance_m
        return {"guides": result.guides, "conflict": result.conflict, "check_cut_short": result.check_cut_short,
                "flown_margin_m": round(margin, 1) if math.isfinite(margin) else None}

    async def _climb(self, epoch: int, row: Row, ids: set[int], sweep: Any, s: VehicleState,
                     t_reading: float) -> None:
        gain = self.cfg.avoidance.sharp_climb_m if row.decision == "sharp_climb" else self.cfg.avoidance.climb_m
        seq = s.mission_current or 1
        leg = self.plan.role_of(seq)
        target = np.array(leg.xy) if leg is not None and leg.role != "return" else np.zeros(2)
        self.manoeuvre = Manoeuvre("climb", epoch, set(ids), self.reading_clock(), resume_seq=seq,
                                   resume_plan=self.plan, decision=row.decision)
        self.reroutes += 1
        reflex = await self.reflex.start(row, target, s.alt_rel_m + gain, t_reading, self._tell)
        try:
            await reflex
        finally:
            if not reflex.done():
                reflex.cancel()
        self.events.emit("climb", epoch=epoch, gain_m=gain, resume_seq=seq)

    # ------------------------------------------------------------------ housekeeping
    async def on_tick(self) -> None:
        s = self.vehicle.state
        now = self.reading_clock()
        for gone in self.obstacles.expire(now):
            self.events.emit("obstacle_forgotten", id=gone.id)
        flying = self.arbiter.flying(s)
        self.sightings.map_returns(self.reader.sweep, s, now, flying=flying)
        self._check_track(s, now, flying)
        self._check_detour(s, flying)
        self._check_route(s, flying)
        self._check_tour_left(s, flying)
        await self.lidar_failsafe.check(self.reader.sweep, s, flying=flying, standing_down=self.standing_down,
                                        tps_remain=bool(self.remaining))
        await self.mission.restore_changed()
        await self._retry_pending(s)
        await self._resume_after_reboot(s)
        m = self.manoeuvre
        if m is None or self.standing_down:
            return
        if m.kind == "climb":
            await self._maybe_end_climb(m, s, now)

    async def _maybe_end_climb(self, m: Manoeuvre, s: VehicleState, now: float) -> None:
        if self.reader.sweep["head"].blocked:
            m.clear_since_s = None
            return
        m.clear_since_s = m.clear_since_s or now
        behind = all(np.dot(heading_vector(s.heading_deg), np.array([o.x_m - s.e_m, o.y_m - s.n_m])) < 0
                     for o in self.obstacles.obstacles if o.id in m.obstacles)
        if (now - m.clear_since_s >= CLIMB_CLEAR_S and behind and m.epoch == self.epoch
                and await self._back_on_route(self._resume_seq(m))):
            self.manoeuvre = None
            self.events.emit("manoeuvre_done", manoeuvre="climb", epoch=m.epoch, resume_seq=m.resume_seq)

    def _resume_seq(self, m: Manoeuvre) -> int:
        """The climb's item to resume at, in the plan in force now (an upload may have replaced the plan
        it was taken from): the same leg where it still is, else the new plan's first item."""
        seq, old, plan = m.resume_seq or 1, m.resume_plan, self.plan
        if old is None or plan is None or plan is old:
            return seq
        leg = old.role_of(seq)
        same = [i for i, other in enumerate(plan.legs, 1) if leg is not None and other.xy == leg.xy]
        return same[0] if same else 1

    async def _back_on_route(self, seq: int) -> bool:
        """AUTO at ``seq`` on a verified mission (the mission owner uploads the plan in force again if a
        reroute cut off by the climb left a half-written one). After ``RESUME_TRIES`` failed uploads the
        aircraft goes home (RTL), told to the ground station: never left circling in GUIDED."""
        if await self.mission.resume_auto_verified(seq):
            self._resume_failures = 0
            return True
        self._resume_failures += 1
        if self._resume_failures < RESUME_TRIES:
            return False  # the next tick tries again
        self._resume_failures = 0
        await self.mission.set_mode(PlaneMode.RTL)
        self.events.emit("route_lost_rtl", tries=RESUME_TRIES, reason="no verified mission to resume")
        with contextlib.suppress(Exception):
            await self.vehicle.statustext("pathguard: no verified mission to resume, RTL", 4)
        return True

    async def _retry_pending(self, s: VehicleState) -> None:
        """A reroute whose upload failed: try again while the situation is the same."""
        pending = self.mission.pending
        if (pending is None or self.standing_down or not s.link_ok or (self._flow is not None and not self._flow.done())
                or time.monotonic() - self.mission.pending_try_t < UPLOAD_RETRY_S):
            return
        plan, seq = pending
        self.mission.pending_try_t = time.monotonic()
        if plan.epoch != self.epoch:
            self.mission.pending = None
            return
        self.events.emit("upload_retry", source=plan.source, epoch=plan.epoch)
        if seq is None:  # the head of this route flies already: the whole route, keeping the current item
            await self._extend(plan)
            return
        if await self.mission.activate(plan) and self.mission.pending is pending:
            self.mission.pending = None
            await self.mission.resume_auto(seq)
            self.events.emit("nn_active" if plan.source == "nn" else "plan_active", source=plan.source,
                             epoch=plan.epoch, retried=True)

    async def _resume_after_reboot(self, s: VehicleState) -> None:
        """After an autopilot reboot: once the link has the mission back on board and verified, AUTO again."""
        seq = self.arbiter.reboot_resume
        if seq is None or not s.link_ok or not getattr(self.vehicle, "mission_on_vehicle_verified", False):
            return
        if not (s.armed and s.home is not None):
            return
        self.arbiter.reboot_resume = None
        try:
            await self.mission.resume_auto(seq)
        except Exception as exc:
            self.arbiter.reboot_resume = seq  # the autopilot is still starting: next tick
            log.warning("reboot_resume_failed", error=str(exc))
            return
        self.events.emit("resume", reason="autopilot rebooted", seq=seq)

    # ------------------------------------------------------------------ results
    def summary(self) -> dict[str, Any]:
        return {"tps_planned": len(self.tps_xy), "tps_visited": [self.labels[i] for i in self.visited],
                "home_reached": self.home_reached, "reroutes": self.reroutes, "replans": self.replans,
                "safety_radius_m": self.cfg.avoidance.safety_radius_m, "latency_ms": self.latency.summary(),
                "failsafes": self.failsafes,
                **self.mission.summary(),
                "worker_restarts": getattr(self.worker, "restarts", 0), "lidar": self._lidar_summary(),
                "link": self._link_summary(),
                "obstacles_sensed": [o.as_dict() for o in self.obstacles.obstacles]}

    def _lidar_summary(self) -> dict[str, Any]:
        health = self.reader.sweep.health
        return {"readings": self.reader.readings, "errors": dict(health.errors), "dropped": health.dropped,
                "error_ratio": round(health.error_ratio, 4)}

    def _link_summary(self) -> dict[str, Any]:
        v = self.vehicle
        return {"reboots": getattr(v, "reboots", 0), "recoveries": list(getattr(v, "recoveries", ())),
                "invalid": dict(getattr(v, "invalid", {}))}

    async def stop(self) -> None:
        self._cancel_flow()
        if self._flow is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._flow
        await self.reflex.release()
