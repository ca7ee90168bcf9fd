"""The daemon: every task pathguard runs, owned by one TaskGroup on one event loop.

Start-up order: planner worker (spawned first, so its import cost is paid before flight),
autopilot link (connect, identify, wait for position and Home), sweep reader, then the
mission (planned, uploaded, verified, started if asked). Then the decision task, DISTANCE_SENSOR
forwarding and the health task run until the mission completes or ``stop`` is set. A task
that fails is reported in the event log and ends the daemon in a safe stop (overrides released,
no upload left half-done) instead of dying silently.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import math
import sys
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pathguard.aircraft import Aircraft
from pathguard.configuration import Config
from pathguard.decision.speed_governor import SpeedGovernor
from pathguard.decision.task import DecisionTask
from pathguard.link import Vehicle
from pathguard.link.state import PlaneMode
from pathguard.logs import get_logger
from pathguard.planning.flown import FlyingModel
from pathguard.planning.worker import PlannerWorker
from pathguard.report.events import EventLog
from pathguard.sensing.aim import TrackAim
from pathguard.sensing.blocking import Attitude
from pathguard.sensing.reader import SweepReader
from pathguard.service.flight_record import TlogTap, TlogWriter
from pathguard.service.flight_state import WAKE_ON as PERSIST_NOW
from pathguard.service.flight_state import FlightStateStore
from pathguard.service.narration import Narrator
from pathguard.service.timeline_recorder import TimelineRecorder

log = get_logger("daemon")

DISTANCE_SENSOR_PERIOD_S = 0.1  # 10 Hz: ArduPilot drops a companion rangefinder after 500 ms silence
HEALTH_PERIOD_S = 1.0
ADOPT_ALT_M = 5.0  # armed above this (relative to Home): in flight
GIL_SWITCH_S = 0.0005  # longest a thread waits for the GIL while another runs Python


def distance_orientation(azimuth_deg: float, elevation_deg: float) -> int:
    """MAV_SENSOR_ORIENTATION of a sector: 24 up, 25 down, else yaw in 45-degree steps."""
    if elevation_deg >= 45.0:
        return 24
    if elevation_deg <= -45.0:
        return 25
    return round((azimuth_deg % 360.0) / 45.0) % 8


def along_orientation(distance_m: float, elevation_deg: float) -> float:
    """A slanted beam's range as the distance along the orientation it is sent as: the vertical
    component for up/down (ArduPilot reads orientation 25 as height above what is below), the
    horizontal one otherwise. A 45-degree down beam seeing ground 40 m away says 28 m below."""
    e = math.radians(elevation_deg)
    return distance_m * (abs(math.sin(e)) if abs(elevation_deg) >= 45.0 else math.cos(e))


def in_flight(s: Any) -> bool:
    """Armed and airborne, or armed in a mode that flies a mission: a restart adopts this flight."""
    return bool(s.armed) and ((math.isfinite(s.alt_rel_m) and s.alt_rel_m > ADOPT_ALT_M) or s.custom_mode in (
        PlaneMode.AUTO, PlaneMode.GUIDED, PlaneMode.RTL, PlaneMode.LOITER, PlaneMode.TAKEOFF))


@dataclass(frozen=True)
class MissionTargets:
    """The TPs to fly, as geodetic points (placed into the autopilot's Home frame on connect)."""

    lat_deg: tuple[float, ...]
    lon_deg: tuple[float, ...]
    labels: tuple[str, ...]
    # Per TP, an (east, north) offset from Home or None: an offset is placed relative to the
    # autopilot's Home, wherever it is (a scenario written in ENU flies at any location).
    offsets_en_m: tuple[tuple[float, float] | None, ...] = ()

    @classmethod
    def from_mission(cls, mission: Any) -> MissionTargets:
        return cls(tuple(tp.lat_deg for tp in mission.tps), tuple(tp.lon_deg for tp in mission.tps),
                   tuple(tp.label for tp in mission.tps))

    def local_xy(self, frame: Any) -> np.ndarray:
        """(N,2) east-north metres in ``frame`` (the autopilot's Home): offsets as given, points converted."""
        xy = np.asarray(frame.en(np.array(self.lat_deg), np.array(self.lon_deg)), dtype=float).reshape(-1, 2)
        for i, offset in enumerate(self.offsets_en_m):
            if offset is not None:
                xy[i] = offset
        return xy


class Daemon:
    def __init__(self, cfg: Config, *, targets: MissionTargets, driver: Any, events: EventLog,
                 url: str | None = None, reading_clock: Callable[[], float] = time.monotonic,
                 speedup: float = 1.0, autostart: bool = True, status: Callable[[str], None] | None = None,
                 prepare: Callable[[Vehicle], Awaitable[None]] | None = None,
                 state_path: str | Path | None = None, timeline: TimelineRecorder | None = None,
                 tlog: TlogWriter | None = None) -> None:
        self.cfg = cfg
        self.targets = targets
        self.driver = driver
        self.events = events
        self.url = url or cfg.autopilot.url
        self.reading_clock = reading_clock
        self.speedup = speedup
        self.autostart = autostart
        self.status = status or (lambda text: None)
        self.prepare = prepare  # runs once the autopilot is ready, before the mission (e.g. a scenario's aircraft)
        # Where the flight's state is kept for a restart in flight (None: not kept, as in `pathguard sim`).
        self.state_store = FlightStateStore(state_path) if state_path is not None else None
        self.timeline = timeline  # samples the flight for its review (None: not kept)
        self.tlog = tlog  # the link's MAVLink traffic, for the flight record (None: not kept)
        self.vehicle: Vehicle | None = None
        self.worker: PlannerWorker | None = None
        self.reader: SweepReader | None = None
        self.decision: DecisionTask | None = None
        self.speed: SpeedGovernor | None = None
        self.ready = asyncio.Event()
        self.failed: BaseException | None = None
        self._avoid_key: tuple[object, ...] | None = None
        self._avoid_m = 0.0

    def _attitude(self) -> Attitude | None:
        s = self.vehicle.state if self.vehicle else None
        if s is None or not math.isfinite(s.alt_rel_m):
            return None
        return Attitude(s.alt_rel_m, s.pitch_deg, s.roll_deg)

    def _avoid_distance(self, speed_m_s: float | None = None) -> float | None:
        """Metres ahead a turn needs now (the autopilot's bank limit and L1) to pass the safety radius, at the
        state's ``turn_speed_m_s`` (groundspeed, or true airspeed where a crosswind or headwind is the faster)."""
        if speed_m_s is None:
            s = self.vehicle.state if self.vehicle else None
            speed_m_s = s.turn_speed_m_s() if s is not None else math.nan
            if not math.isfinite(speed_m_s):
                return None
        aircraft = self.vehicle.aircraft if self.vehicle else Aircraft()
        key = (aircraft, speed_m_s, self.cfg.avoidance.safety_radius_m)
        if key != self._avoid_key:  # asked for every LIDAR reading; the speed changes with telemetry only
            self._avoid_key, self._avoid_m = key, aircraft.avoid_distance_m(speed_m_s, key[2])
        return self._avoid_m

    def _airspeed(self) -> float | None:
        s = self.vehicle.state if self.vehicle else None
        return s.airspeed_m_s if s is not None and math.isfinite(s.airspeed_m_s) else None

    async def run(self, stop: asyncio.Event | None = None) -> None:
        stop = stop or asyncio.Event()
        cfg = self.cfg
        # MAVSDK's and the transport's threads hand bytes over through Python: with the default 5 ms
        # GIL switch interval, a burst of work on the loop could hold a reflex command that long.
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_S))
        self.status("starting planner worker")
        async with PlannerWorker(margin_s=cfg.planner.worker_margin_s) as worker:
            self.worker = worker
            self.status(f"waiting for autopilot on {self.url}")
            vehicle = Vehicle(cfg.autopilot, cfg.mission, url=self.url)
            self.vehicle = vehicle
            try:
                await vehicle.connect()
                if self.tlog is not None:
                    vehicle.add_byte_tap(TlogTap(self.tlog))
                self.events.emit("link_up", url=self.url, autopilot=vehicle.identity.autopilot,
                                 vehicle=vehicle.identity.vehicle, firmware=vehicle.identity.firmware)
                self.status("waiting for position and home")
                await vehicle.wait_ready()
                if self.prepare is not None:
                    self.status("preparing the autopilot")
                    await self.prepare(vehicle)
                aircraft = await vehicle.read_aircraft()
                self.events.emit("aircraft", **aircraft.__dict__, turn_radius_m=round(aircraft.turn_radius_m(
                    aircraft.airspeed_cruise_m_s), 1), avoid_distance_m=round(self._avoid_distance(
                        aircraft.airspeed_cruise_m_s), 1), max_range_m=cfg.lidar.max_range_m)
                self.speed = SpeedGovernor(vehicle, cfg, self.events, speedup=self.speedup)
                plan = self.speed.plan
                if not plan.protected:  # the event below logs it at info too
                    log.warning("speed_plan", text=plan.describe())
                self.events.emit("speed_plan", **plan.summary())
                if not in_flight(vehicle.state):
                    await self.speed.hold_takeoff_airspeed(cfg.avoidance.takeoff_airspeed_hold)
                await self._fly(vehicle, worker, stop)
            finally:
                if self.decision is not None:
                    await self.decision.stop()
                await vehicle.close()

    async def _fly(self, vehicle: Vehicle, worker: PlannerWorker, stop: asyncio.Event) -> None:
        frame = vehicle.frame
        tps_xy = self.targets.local_xy(frame)
        self.reader = SweepReader(self.cfg.lidar, attitude=self._attitude, airspeed=self._airspeed,
                                  avoid_distance=self._avoid_distance, clock=self.reading_clock)
        flying = FlyingModel.of(vehicle.aircraft, self.speed.plan.target_m_s if self.speed else None,
                                frame.alt_m + self.cfg.mission.cruise_alt_m)
        self.decision = DecisionTask(self.cfg, vehicle, self.reader, worker, self.events, tps_xy,
                                     list(self.targets.labels), reading_clock=self.reading_clock,
                                     speedup=self.speedup, autostart=self.autostart, flying=flying)
        narrator = Narrator(self.events, vehicle)
        async with asyncio.TaskGroup() as tg:
            narrating = tg.create_task(narrator.run(), name="narrator")
            sensing = tg.create_task(self.reader.run(self.driver), name="sweep-reader")
            forward = tg.create_task(self._forward_distances(vehicle), name="distance-sensor")
            schedule = getattr(self.driver, "schedule", None)  # a pointed single beam (a scanner has none)
            aiming = (tg.create_task(TrackAim(schedule).run(vehicle), name="lidar-aim")
                      if schedule is not None and schedule.aim_limit_deg > 0 else None)
            recording = tg.create_task(self.timeline.run(self), name="timeline") if self.timeline else None
            # Everything start-up made lives as long as the daemon: out of the collector's sight, a
            # full collection (30-50 ms over MAVSDK, numpy and the planner) never stalls a long flight.
            gc.collect()
            gc.freeze()
            saved = self.state_store.load() if self.state_store is not None else None
            if in_flight(vehicle.state):
                self.status("adopting the flight in progress")
                await self.decision.adopt(saved)
            else:
                self.status("uploading mission")
                await self.decision.start_mission()
            persisting = None
            if self.state_store is not None:
                wake = asyncio.Event()
                self.events.listeners.append(lambda e: wake.set() if e["kind"] in PERSIST_NOW else None)
                persisting = tg.create_task(self.state_store.keep(self.decision.snapshot, wake=wake),
                                            name="flight-state")
                self.decision.persist_now = self.state_store.save_now
            self.ready.set()
            self.events.emit("ready", tps=len(tps_xy))
            deciding = tg.create_task(self.decision.run(), name="decision")
            health = tg.create_task(self._health(), name="health")
            governing = tg.create_task(self.speed.run(), name="speed-governor")
            done = asyncio.create_task(self.decision.completed.wait())
            stopping = asyncio.create_task(stop.wait())
            await asyncio.wait({done, stopping, deciding}, return_when=asyncio.FIRST_COMPLETED)
            for task in (done, stopping, deciding, health, governing, forward, aiming, sensing, narrating, persisting,
                         recording):
                if task is not None:
                    task.cancel()
        await self.speed.restore()
        self.events.emit("stopped", completed=self.decision.completed.is_set())

    async def _forward_distances(self, vehicle: Vehicle) -> None:
        """DISTANCE_SENSOR per sector, so ArduPilot logs the ranges and a GCS can show them."""
        sectors = self.cfg.lidar.sectors
        orientation = {name: distance_orientation(s.azimuth_deg, s.elevation_deg) for name, s in sectors.items()}
        max_m = {name: along_orientation(self.cfg.lidar.max_range_m, s.elevation_deg) for name, s in sectors.items()}
        while True:
            await asyncio.sleep(DISTANCE_SENSOR_PERIOD_S)
            sweep = self.reader.sweep
            for name, o in orientation.items():
                sector = sweep[name]
                if sector.valid:
                    r = sector.range_m
                    r = along_orientation(r, sectors[name].elevation_deg) if r is not None and math.isfinite(r) else r
                    with contextlib.suppress(Exception):
                        vehicle.send_distance_sensor(o, r, max_m=max_m[name])

    async def _health(self) -> None:
        while True:
            await asyncio.sleep(HEALTH_PERIOD_S)
            d, s = self.decision, self.vehicle.state
            sweep = self.reader.sweep
            lidar = f"{sweep.health.readings_per_s:.0f} Hz" if sweep.healthy else "UNHEALTHY"
            self.status(f"flying mission, {len(d.visited)}/{len(d.tps_xy)} TPs, "
                        f"lidar {lidar}, link {'up' if s.link_ok else 'LOST'}")
