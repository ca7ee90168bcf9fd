"""One scenario flown end to end: the built-in simulator, the unchanged daemon, and the report.

The simulated autopilot runs in its own thread and speaks MAVLink over loopback UDP; the
daemon connects to it through the real MAVSDK exactly as it would to ArduPlane. The simulated
LIDAR ray-casts from the simulator's true pose. Scenario faults are injected on time or on
the daemon's events. What the flight leaves (a flight record, as `pathguard run` leaves one):
``events.jsonl``, ``timeline.jsonl``, ``flight.tlog`` (the MAVLink traffic between the daemon and the
simulated autopilot), ``summary.json``, ``route.png`` and ``timeline.png``.

With ``autopilot_url`` an external autopilot (ArduPlane SITL) flies instead: no built-in one is
started, the scenario is placed at that autopilot's Home, the LIDAR's pose and the flown track
come from its telemetry, and what the daemon does is told to its ground station as STATUSTEXT.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import socket
import time
from collections.abc import Awaitable, Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from pathguard.aircraft import REACTION_S
from pathguard.configuration import Config, load_config
from pathguard.errors import first_cause
from pathguard.logs import get_logger
from pathguard.missions import GeoPoint, Mission, TargetPoint, load_mission, write_waypoints
from pathguard.report.events import EventLog
from pathguard.service.daemon import Daemon, MissionTargets
from pathguard.service.flight_record import TIMELINE, TLOG, TlogWriter
from pathguard.service.lidar_factory import with_pose_telemetry
from pathguard.service.loop_lag import LoopLagMonitor
from pathguard.service.timeline_recorder import TimelineRecorder
from pathguard.sim.autopilot import SimAutopilot
from pathguard.sim.faults import (
    COMPANION_FAULTS,
    TRIGGER_TIMEOUT_S,
    TRIGGERS,
    apply_autopilot_fault,
    apply_companion_fault,
)
from pathguard.sim.home_world import HomeWorld
from pathguard.sim.lidar import SimLidar
from pathguard.sim.scenario import Scenario, load_scenario
from pathguard.sim.telemetry_pose import PoseSample, TelemetryPose, sample_of

log = get_logger("sim_flight")

SAMPLE_S = 0.02  # wall period of the truth sampler (track, clearance)
SIM_LAG_BUDGET_S = REACTION_S / 2  # loop lag p99 in simulated time a fast-forwarded flight may have: half the
# reaction time every avoidance distance is sized with
SLOWEST_SPEEDUP = 5.0  # where flying again slower stops: the flight at the last speedup stands


def slower_speedups(start: float, slowest: float = SLOWEST_SPEEDUP) -> list[float]:
    """``start`` and each half of it down to ``slowest``: the speedups a flight is flown at until its
    summary says the fast-forward was honest (``loop_lag_ms.fast_forward_ok``); the last one stands."""
    out = [float(start)]
    while out[-1] / 2 >= slowest:
        out.append(out[-1] / 2)
    return out


T = TypeVar("T")


async def until_honest(fly_at: Callable[[float], Awaitable[T]], summary_of: Callable[[T], dict[str, Any]],
                       speedup: float, slowest: float = SLOWEST_SPEEDUP) -> list[T]:
    """Fly at ``speedup``, and again at each half of it down to ``slowest`` while the flight's summary says its
    event loop fell behind the simulated clock (``loop_lag_ms.fast_forward_ok`` False): a lagging daemon
    reacts later than the aircraft's would. Every flight flown, in order; the last one stands."""
    flown: list[T] = []
    for rung in slower_speedups(speedup, slowest):
        flown.append(await fly_at(rung))
        if (summary_of(flown[-1]).get("loop_lag_ms") or {}).get("fast_forward_ok") is not False:
            break
    return flown


def box_corners(box: Any) -> np.ndarray:
    """Plan-view corners of a box obstacle (yaw clockwise from north)."""
    half = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [box.size_e_m / 2, box.size_n_m / 2]
    yaw = math.radians(box.yaw_deg)
    rot = np.array([[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]])
    return half @ rot.T + [box.e_m, box.n_m]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def scenario_targets(scenario: Scenario) -> MissionTargets:
    path = scenario.mission_path()
    if path is not None:
        return MissionTargets.from_mission(load_mission(path))
    enu = np.array(scenario.tp_enu(), dtype=float)
    lat, lon, _ = scenario.frame.to_geodetic(enu[:, :2])
    labels = tuple(p.name or f"TP{i + 1}" for i, p in enumerate(scenario.tps))
    offsets = tuple((float(p.e_m), float(p.n_m)) if p.e_m is not None and p.n_m is not None else None
                    for p in scenario.tps)
    return MissionTargets(tuple(map(float, np.atleast_1d(lat))), tuple(map(float, np.atleast_1d(lon))), labels,
                          offsets)


def write_scenario_mission(scenario: Scenario, path: Path) -> Path:
    """The scenario's TPs as a .waypoints mission file (what `pathguard run` flies)."""
    targets = scenario_targets(scenario)
    home = scenario.home
    tps = tuple(TargetPoint(lat, lon, scenario.mission.cruise_alt_m, label)
                for lat, lon, label in zip(targets.lat_deg, targets.lon_deg, targets.labels, strict=True))
    write_waypoints(path, Mission(str(path), GeoPoint(home.lat_deg, home.lon_deg, home.alt_amsl_m), tps))
    return path


def flight_config(base: Config, scenario: Scenario, url: str, seed: int) -> Config:
    """The config the daemon flies a scenario with: the user's, with the scenario's mission and sensor."""
    m, lidar = scenario.mission, scenario.lidar
    return replace(
        base,
        autopilot=replace(base.autopilot, url=url),
        mission=replace(base.mission, cruise_alt_m=m.cruise_alt_m, takeoff_alt_m=m.takeoff_alt_m,
                        acceptance_radius_m=m.acceptance_radius_m, takeoff=True),
        lidar=replace(base.lidar, driver="sim", rate_hz=lidar.rate_hz, max_range_m=lidar.max_range_m),
        planner=replace(base.planner, seed=base.planner.seed if base.planner.seed is not None else seed),
    )


class ClearanceWatch:
    """The true clearance of a flown track from a world's obstacles: its minimum and the collisions
    (entering an obstacle is one, however many samples stay inside), each told as a ``collision`` event."""

    def __init__(self, world: Any, events: Callable[[], EventLog | None]) -> None:
        self.world = world
        self.events = events
        self.min_m = math.inf
        self.collisions = 0
        self._inside = False

    def record(self, here: np.ndarray, before: np.ndarray | None = None) -> None:
        """``here``, and with ``before`` the straight line flown from it, checked every metre or so."""
        if not self.world.obstacles:
            return
        if before is None:
            swept = here[None, :]
        else:
            steps = max(1, int(np.ceil(np.linalg.norm(here - before))))
            swept = before + np.linspace(0.0, 1.0, steps + 1)[:, None] * (here - before)
        clearance = float(np.min(self.world.clearance_many(swept)))
        self.min_m = min(self.min_m, clearance)
        inside = clearance <= 0.0
        if inside and not self._inside:
            self.collisions += 1
            if (events := self.events()) is not None:
                events.emit("collision", e_m=round(float(here[0]), 1), n_m=round(float(here[1]), 1),
                            alt_m=round(float(here[2]), 1))
        self._inside = inside


class SimFlight:
    """``async with SimFlight(scenario) as flight: await flight.finished()``; then ``flight.summary()``."""

    def __init__(self, scenario: str | Path | Scenario, *, out_dir: str | Path | None = None, speedup: float = 10.0,
                 config: Config | None = None, seed: int = 0, warmup_s: float = 2.0,
                 autopilot_url: str | None = None, scenario_aircraft: bool = True) -> None:
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.out_dir = Path(out_dir) if out_dir else None
        self.speedup = speedup
        self.seed = seed
        self.warmup_s = warmup_s
        self.base_config = config or load_config()
        self.sim: SimAutopilot | None = None
        self.daemon: Daemon | None = None
        self.lidar: SimLidar | None = None
        self.events: EventLog | None = None
        self.track: list[tuple[float, float, float]] = []
        # (simulated s, east, north, altitude, roll deg, groundspeed) as flown, for comparing flights
        self.samples: list[tuple[float, float, float, float, float, float]] = []
        self.faults: list[dict[str, Any]] = []
        self._tasks: list[asyncio.Task] = []
        self.loop_lag = LoopLagMonitor()
        self._stop = asyncio.Event()
        self._t_start_s: float | None = None
        self._t_end_s: float | None = None
        self._wall0 = time.monotonic()
        self.world = self.scenario.make_world()
        # An external autopilot (SITL) flies wherever its Home is: the scenario is placed there.
        self.autopilot_url = autopilot_url
        # Against an external autopilot: fly the scenario's [vehicle] (True) or the autopilot's own aircraft.
        self.scenario_aircraft = scenario_aircraft
        self.autopilot_setup: dict[str, Any] | None = None
        if autopilot_url:
            self.world = HomeWorld(self.scenario, self._autopilot_home)
        self.clearance = ClearanceWatch(self.world, lambda: self.events)
        self.status_text = ""
        self.timeline: TimelineRecorder | None = None
        self.tlog: TlogWriter | None = None
        self._world_written = False

    # ------------------------------------------------------------------ lifecycle
    def _open_record(self, pose: Any) -> None:
        """The timeline and the tlog beside the events, as in a `pathguard run` record."""
        if self.out_dir is None:
            return
        for name in (TIMELINE, TLOG):
            (self.out_dir / name).unlink(missing_ok=True)
        self.timeline = TimelineRecorder(self.out_dir / TIMELINE, pose=pose, true_clearance=self._true_clearance)
        self.tlog = TlogWriter(self.out_dir / TLOG)

    def _true_clearance(self, e: float, n: float, alt: float) -> float | None:
        if not self.world.obstacles:
            return None
        return float(self.world.clearance_many(np.array([[e, n, alt]]))[0])

    def _truth_pose(self) -> tuple[float, float, float] | None:
        t = self.sim.truth if self.sim is not None else None
        return (t.e_m, t.n_m, t.alt_rel_m) if t is not None else None

    async def __aenter__(self) -> SimFlight:
        if self.autopilot_url:
            return await self._enter_external()
        port = free_udp_port()
        self.sim = SimAutopilot(f"udpout:127.0.0.1:{port}", scenario=self.scenario, speedup=self.speedup,
                                warmup_s=self.warmup_s, seed=self.seed)
        self.sim.start()
        sim = self.sim
        cfg = flight_config(self.base_config, self.scenario, f"udpin://127.0.0.1:{port}", self.seed)
        self.config = cfg
        events_path = self.out_dir / "events.jsonl" if self.out_dir else None
        if self.out_dir:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            events_path.unlink(missing_ok=True)
        self.events = EventLog(events_path, clock=lambda: sim.sim_time_s)
        spec = self.scenario.lidar
        self.lidar = SimLidar(self.world, lambda: sim.truth, cfg.lidar, rate_hz=spec.rate_hz, noise_m=spec.noise_m,
                              dropout_p=spec.dropout_p, seed=self.seed, clock=lambda: sim.sim_time_s,
                              max_range_m=spec.max_range_m)
        self._open_record(self._truth_pose)
        self.daemon = Daemon(cfg, targets=scenario_targets(self.scenario), driver=self.lidar, events=self.events,
                             reading_clock=lambda: sim.sim_time_s, speedup=self.speedup, autostart=True,
                             status=self._set_status, timeline=self.timeline, tlog=self.tlog)
        self._tasks = [asyncio.create_task(self._run_daemon(), name="daemon"),
                       asyncio.create_task(self._sample(), name="truth-sampler"),
                       asyncio.create_task(self._inject_faults(), name="faults"),
                       asyncio.create_task(self.loop_lag.run(), name="loop-lag")]
        return self

    async def _enter_external(self) -> SimFlight:
        """Against an external autopilot: no built-in one; the LIDAR's pose and the flown track come
        from the link's telemetry, the obstacles from the scenario placed at the autopilot's Home."""
        cfg = with_pose_telemetry(flight_config(self.base_config, self.scenario, self.autopilot_url, self.seed))
        self.config = cfg
        events_path = self.out_dir / "events.jsonl" if self.out_dir else None
        if self.out_dir:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            events_path.unlink(missing_ok=True)
        self.events = EventLog(events_path, clock=self.now_s)
        spec = self.scenario.lidar
        pose = TelemetryPose(self._vehicle_state, speedup=self.speedup)
        self.lidar = SimLidar(self.world, pose, cfg.lidar, rate_hz=spec.rate_hz, noise_m=spec.noise_m,
                              dropout_p=spec.dropout_p, seed=self.seed, clock=self.now_s, max_range_m=spec.max_range_m)
        self._open_record(None)  # the telemetry's position: no truth to read from an external autopilot
        self.daemon = Daemon(cfg, targets=scenario_targets(self.scenario), driver=self.lidar, events=self.events,
                             reading_clock=self.now_s, speedup=self.speedup, autostart=True, status=self._set_status,
                             prepare=self._prepare_autopilot, timeline=self.timeline, tlog=self.tlog)
        self._tasks = [asyncio.create_task(self._run_daemon(), name="daemon"),
                       asyncio.create_task(self._sample_telemetry(), name="telemetry-sampler"),
                       asyncio.create_task(self._inject_faults(), name="faults"),
                       asyncio.create_task(self.loop_lag.run(), name="loop-lag")]
        skipped = [f.kind for f in self.scenario.faults if f.kind not in COMPANION_FAULTS]
        if skipped:
            # Their hooks live in the built-in autopilot: an external one is flown as it is.
            self.events.emit("faults_skipped", kinds=skipped, reason="external autopilot")
        return self

    async def _prepare_autopilot(self, vehicle: Any) -> None:
        """The scenario's aircraft and wind on the external autopilot, read back, and the heading checked."""
        from pathguard.sim.autopilot_setup import apply_scenario

        report = await apply_scenario(vehicle, self.scenario, aircraft=self.scenario_aircraft)
        self.autopilot_setup = report.summary()
        self.events.emit("autopilot_setup", **self.autopilot_setup)

    def now_s(self) -> float:
        """Simulated time: the built-in autopilot's clock, or wall time x speedup against an external one."""
        if self.sim is not None:
            return self.sim.sim_time_s
        return (time.monotonic() - self._wall0) * self.speedup

    def _vehicle_state(self) -> Any:
        vehicle = self.daemon.vehicle if self.daemon is not None else None
        return vehicle.state if vehicle is not None else None

    def _autopilot_home(self) -> Any:
        state = self._vehicle_state()
        return state.home if state is not None else None

    def _set_status(self, text: str) -> None:
        self.status_text = text

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def close(self) -> None:
        self._stop.set()
        daemon_task = self._tasks[0] if self._tasks else None
        if daemon_task is not None:
            with contextlib.suppress(asyncio.TimeoutError, asyncio.CancelledError, Exception):
                await asyncio.wait_for(asyncio.shield(daemon_task), 10.0)
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        if self.sim is not None:
            await asyncio.to_thread(self.sim.stop)
        self._write_world()
        for closing in (self.events, self.timeline, self.tlog):
            if closing is not None:
                closing.close()

    async def _run_daemon(self) -> None:
        try:
            await self.daemon.run(self._stop)
        except Exception as exc:
            cause = first_cause(exc)
            log.exception("daemon_failed", error=str(cause))
            self.events.emit("daemon_failed", error=f"{type(cause).__name__}: {cause}")
            raise

    async def finished(self, timeout_s: float | None = None) -> bool:
        """Wait until the mission completes (True), the daemon stops, or ``timeout_s`` wall seconds pass."""
        timeout_s = timeout_s if timeout_s is not None else self.default_timeout_s()
        while self.daemon.decision is None:
            if self._tasks[0].done():
                return False
            await asyncio.sleep(0.05)
        done = asyncio.create_task(self.daemon.decision.completed.wait())
        try:
            await asyncio.wait({done, self._tasks[0]}, timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED)
        finally:
            done.cancel()
        return self.daemon.decision.completed.is_set()

    def default_timeout_s(self) -> float:
        """Wall time a scenario may take: three times its tour at cruise speed, at the speedup."""
        enu = np.array([(0.0, 0.0)] + [tuple(p[:2]) for p in self.scenario.tp_enu()] + [(0.0, 0.0)])
        tour_m = float(np.hypot(*np.diff(enu, axis=0).T).sum()) if len(enu) > 2 else 5000.0
        ready_s = self.base_config.autopilot.ready_timeout_s if self.autopilot_url else 0.0  # SITL boots ~20 s
        return 30.0 + ready_s + 3.0 * tour_m / self.scenario.vehicle.cruise_m_s / self.speedup

    # ------------------------------------------------------------------ truth
    async def _sample(self) -> None:
        sim = self.sim
        while True:
            await asyncio.sleep(SAMPLE_S)
            t = sim.truth
            if not t.armed and self._t_start_s is None:
                continue
            if self._t_start_s is None:
                self._t_start_s = t.sim_time_s
            here = np.array([t.e_m, t.n_m, t.alt_rel_m])
            self.samples.append((t.sim_time_s, t.e_m, t.n_m, t.alt_rel_m, t.roll_deg, t.groundspeed_m_s))
            self._record(here)
            d = self.daemon.decision
            if d is not None and d.completed.is_set() and self._t_end_s is None:
                self._t_end_s = t.sim_time_s

    def _record(self, here: np.ndarray, before: np.ndarray | None = None) -> None:
        """One position of the track, and its clearance (along the line from ``before``, when given)."""
        self.track.append(tuple(map(float, here)))
        self.clearance.record(here, before)

    @property
    def collisions(self) -> int:
        return self.clearance.collisions

    @property
    def min_clearance_m(self) -> float:
        return self.clearance.min_m

    async def _sample_telemetry(self) -> None:
        """The track and clearance from each new telemetry position (no truth to read from an external
        autopilot); clearance is checked along the straight line between samples, every metre or so."""
        last: PoseSample | None = None
        while True:
            await asyncio.sleep(SAMPLE_S)
            d = self.daemon.decision
            if d is not None and d.completed.is_set() and self._t_end_s is None:
                self._t_end_s = self.now_s()
            state = self._vehicle_state()
            sample = sample_of(state)
            if sample is None or (last is not None and sample.t_s <= last.t_s):
                continue
            if not state.armed and self._t_start_s is None:
                continue
            if self._t_start_s is None:
                self._t_start_s = self.now_s()
            here = np.array([sample.e_m, sample.n_m, sample.alt_rel_m])
            self.samples.append((self.now_s(), sample.e_m, sample.n_m, sample.alt_rel_m, sample.roll_deg,
                                 sample.groundspeed_m_s))
            self._record(here, None if last is None else np.array([last.e_m, last.n_m, last.alt_rel_m]))
            last = sample

    # ------------------------------------------------------------------ faults
    async def _inject_faults(self) -> None:
        async with asyncio.TaskGroup() as tg:
            for spec in self.scenario.faults:
                if self.sim is not None or spec.kind in COMPANION_FAULTS:
                    tg.create_task(self._one_fault(spec))

    async def _one_fault(self, spec: Any) -> None:
        applied = False
        if spec.trigger is not None:
            while self.events is None:
                await asyncio.sleep(0.01)
            trigger = TRIGGERS[spec.trigger]

            def at_trigger(event: dict[str, Any]) -> None:
                # A NACK with no delay is armed as the trigger is emitted: the upload the same detection
                # starts a few milliseconds later must meet it, not outrun a task still waking up.
                nonlocal applied
                if not applied and event["kind"] == trigger:
                    applied = True
                    self.apply_fault(spec)

            if not spec.delay_s and spec.kind == "upload_reject":
                self.events.listeners.append(at_trigger)
            try:
                await self.events.wait_for(trigger, timeout=TRIGGER_TIMEOUT_S)
            finally:
                if at_trigger in self.events.listeners:
                    self.events.listeners.remove(at_trigger)
            await asyncio.sleep(spec.delay_s / self.speedup)
        else:
            while self.now_s() < spec.at_s:
                await asyncio.sleep(0.01)
        record = {"fault": spec.kind, "sim_t_s": round(self.now_s(), 2), "duration_s": spec.duration_s}
        if not applied:
            self.apply_fault(spec)
        self.faults.append(record)
        self.events.emit("fault_injected", **record)

    def apply_fault(self, spec: Any) -> None:
        if spec.kind in COMPANION_FAULTS:
            # The LIDAR's clock is the simulator's; the worker's is wall time.
            apply_companion_fault(spec, self.lidar, self.daemon, wall_s_per_sim_s=1.0 / self.speedup)
        else:
            apply_autopilot_fault(spec, self.sim)

    # ------------------------------------------------------------------ report
    def summary(self) -> dict[str, Any]:
        d = self.daemon.decision
        base = d.summary() if d is not None else {"tps_planned": len(self.scenario.tps), "tps_visited": [],
                                                  "home_reached": False, "reroutes": 0, "replans": 0,
                                                  "latency_ms": {}}
        track = np.array(self.track).reshape(-1, 3)
        distance = float(np.hypot(*np.diff(track[:, :2], axis=0).T).sum()) if len(track) > 1 else 0.0
        end = self._t_end_s if self._t_end_s is not None else self.now_s()
        flight_time = end - self._t_start_s if self._t_start_s is not None else 0.0
        all_visited = len(base["tps_visited"]) == base["tps_planned"]
        completed = bool(d is not None and d.completed.is_set() and all_visited and self.collisions == 0)
        return {
            "scenario": self.scenario.name,
            "completed": completed,
            **base,
            "min_clearance_m": round(self.min_clearance_m, 2) if math.isfinite(self.min_clearance_m) else None,
            "collisions": self.collisions,
            "flight_time_s": round(flight_time, 1),
            "distance_m": round(distance, 1),
            **self._tp_approach(track),
            **({"predicted": predicted} if (predicted := self._predicted(base)) else {}),
            "faults": self.faults,
            "speedup": self.speedup,
            "loop_lag_ms": self._loop_lag_ms(),
            "wall_time_s": round(time.monotonic() - self._wall0, 1),
            "autopilot": self.autopilot_url or "built-in",
            **({"autopilot_setup": self.autopilot_setup} if self.autopilot_url else {}),
        }

    def _loop_lag_ms(self) -> dict[str, Any]:
        """How late the event loop ran (wall ms), and that lag in simulated time: run faster than real time, a
        loop that falls behind stretches every reaction by the speedup, so the flight no longer shows what the
        daemon does at 1x. ``fast_forward_ok``: the p99 in simulated time is within SIM_LAG_BUDGET_S, and the
        simulated LIDAR kept up: more LIDAR failsafes than LIDAR faults injected is the rig starved (its 200
        simulated ms of staleness are 8 wall ms at 25x), not the daemon's flight (``lidar_fell_behind``)."""
        lags = np.array([lag for _t, lag in self.loop_lag.samples]) * 1000.0
        if not len(lags):
            return {"n": 0, "p50": None, "p99": None, "max": None, "p99_sim": None, "fast_forward_ok": None}
        p99 = float(np.percentile(lags, 99))
        injected = sum(f.kind.startswith("lidar_") for f in self.scenario.faults)
        behind = self.events is not None and injected < sum(
            e.get("cause") == "lidar_unhealthy" for e in self.events.of_kind("failsafe"))
        return {"n": len(lags), "p50": round(float(np.median(lags)), 2), "p99": round(p99, 2),
                "max": round(float(lags.max()), 2), "p99_sim": round(p99 * self.speedup, 1),
                "lidar_fell_behind": behind,
                "fast_forward_ok": p99 * self.speedup / 1000.0 <= SIM_LAG_BUDGET_S and not behind}

    def _tp_approach(self, track: np.ndarray) -> dict[str, Any]:
        """How close the true track came to each TP: ArduPlane takes a TP it flies past outside its
        acceptance radius too ("Passed waypoint"), so a TP taken is not always a TP overflown."""
        d = self.daemon.decision
        if d is None or len(track) < 2 or not len(d.tps_xy):
            return {}
        from pathguard.planning.flown import closest_approach_m

        closest = closest_approach_m(track[:, :2], d.tps_xy)
        accept = self.daemon.cfg.mission.acceptance_radius_m
        return {"tp_closest_m": {"p50": round(float(np.median(closest)), 1), "max": round(float(closest.max()), 1)},
                "tps_outside_acceptance": int(np.count_nonzero(closest > accept))}

    def _predicted(self, base: dict[str, Any]) -> dict[str, Any] | None:
        """The initial plan's flight as predicted (``planning.flown``) against the flight, from the first TP
        taken to the last: only for a flight that kept to that plan (no reroute, replan or resume)."""
        d = self.daemon.decision
        events = self.events
        if d is None or d.initial_plan is None or d.flying is None or events is None or base["reroutes"] \
                or base["replans"] or events.of_kind("resume_route") or len(base["tps_visited"]) < 2:
            return None
        from pathguard.planning.flown import predict_flown, predicted_m

        plan = d.initial_plan
        rows = [i for i, leg in enumerate(plan.legs) if leg.role not in ("takeoff", "return")]
        tp_rows = [k for k, i in enumerate(rows) if plan.legs[i].role == "tp"]
        xy = np.array([plan.legs[i].xy for i in rows], dtype=float)
        model = d.flying  # what the planner priced the tour with: the autopilot's aircraft at the governed speed
        radius = self.daemon.cfg.mission.acceptance_radius_m  # the scenario's, as flown, unless the plan chose one
        accept = np.array([radius if plan.legs[i].accept_m is None else plan.legs[i].accept_m for i in rows])
        prediction = predict_flown(xy, accept, model)
        reached = events.of_kind("tp_reached")
        t0, t1 = reached[0]["sim_t_s"], reached[-1]["sim_t_s"]
        samples = np.array([(t, e, n) for t, e, n, *_ in self.samples]).reshape(-1, 3)
        inside = samples[(samples[:, 0] >= t0) & (samples[:, 0] <= t1)]
        flown = float(np.hypot(*np.diff(inside[:, 1:], axis=0).T).sum()) if len(inside) > 1 else 0.0
        expected = predicted_m(prediction, tp_rows[0], tp_rows[-1])
        return {"airspeed_m_s": model.airspeed_m_s, "turn_radius_m": round(model.turn_radius_m(), 1),
                "tour_m": round(prediction.length_m, 1), "first_to_last_tp_m": round(expected, 1),
                "flown_first_to_last_tp_m": round(flown, 1),
                "tps_passed": int(np.count_nonzero(~prediction.reached[tp_rows])),
                "difference_pct": round(100.0 * (flown - expected) / expected, 1) if expected > 0 else None}

    def _write_world(self) -> None:
        """The true obstacles, once they are placed (at an external autopilot's Home, known only in flight)."""
        if self.timeline is None or self._world_written:
            return
        with contextlib.suppress(Exception):
            circles = [(o.e_m, o.n_m, o.radius_m) for o in self.world.obstacles if hasattr(o, "radius_m")]
            polygons = [box_corners(o) for o in self.world.obstacles if hasattr(o, "size_e_m")]
            self.timeline.write_world(circles, polygons)
            self._world_written = True

    def write_report(self, out_dir: str | Path | None = None) -> dict[str, Any]:
        """summary.json beside the record, and the record's pictures drawn from it (as `pathguard review` does)."""
        from pathguard.report.review import draw_record

        out = Path(out_dir or self.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        summary = self.summary()
        lag = summary["loop_lag_ms"]
        if lag["fast_forward_ok"] is False:
            log.warning("fast_forward_lagged", speedup=self.speedup, loop_lag_p99_ms=lag["p99"],
                        loop_lag_p99_sim_ms=lag["p99_sim"], budget_sim_ms=SIM_LAG_BUDGET_S * 1000.0,
                        lidar_fell_behind=lag["lidar_fell_behind"],
                        hint="the loop or the simulated LIDAR fell behind the simulated clock: fly slower (--speedup)")
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        self._write_world()
        for flushing in (self.events, self.timeline, self.tlog):
            if flushing is not None:
                flushing.flush()
        draw_record(self.out_dir or out, out)
        return summary
