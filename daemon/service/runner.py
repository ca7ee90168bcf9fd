"""`pathguard run`: the daemon as systemd starts it — readiness, watchdog, signals, flight record.

The ``Daemon`` does the flying; this module wraps it for a service manager:

* READY=1 once the configuration is loaded, the autopilot link is up and the LIDAR is
  delivering (``[service] ready_when`` picks how far to wait, for a bench without a sensor);
  the link's wait is bounded by ``[autopilot] connect_timeout_s``, the LIDAR's by
  ``[service] lidar_timeout_s``. STATUS= follows what the daemon is doing.
* WATCHDOG=1 from the event loop at half ``WATCHDOG_USEC``, only while the loop keeps time and the
  daemon runs. A LIDAR outage is the in-flight failsafe's job, not a restart's.
* SIGTERM/SIGINT: STOPPING=1, the daemon stops (overrides released, no new upload, link closed,
  planner worker stopped), the record is flushed; exit 0 within ``[service] stop_timeout_s`` + 1 s.
  SIGHUP: the configuration is re-read; a valid one replaces the settings that apply in flight,
  an invalid one is reported and the old one kept.
* One flight record per run: the link's MAVLink traffic as ``flight.tlog``, ``events.jsonl``,
  ``summary.json``.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from datetime import UTC, datetime
from typing import Any

from pathguard.configuration import Config, load_config
from pathguard.drivers.base import LidarDriver
from pathguard.errors import InputError, first_cause
from pathguard.logs import configure_logging, flush_logs, get_logger
from pathguard.missions import load_mission
from pathguard.report.events import EventLog
from pathguard.service.daemon import Daemon, MissionTargets
from pathguard.service.flight_record import FlightRecord, TlogWriter, state_dir_from_env
from pathguard.service.flight_state import FILE_NAME as FLIGHT_STATE_FILE
from pathguard.service.sd_notify import Notifier, watchdog_task
from pathguard.service.timeline_recorder import TimelineRecorder

log = get_logger("runner")

# Test-only: with this set to a number of seconds, SIGUSR1 blocks the event loop that long
# (a stalled loop must stop the watchdog pings; tests prove it on the real process).
STALL_ENV = "PATHGUARD_TEST_STALL_S"
# Sections a SIGHUP applies in flight; the others (link, mission, sensor) need a restart.
LIVE_SECTIONS = ("avoidance", "planner", "log", "service")
RESTART_SECTIONS = ("autopilot", "mission", "lidar")
FLUSH_PERIOD_S = 1.0
ROTATE_PERIOD_S = 60.0
LINK_MARGIN_S = 35.0  # planner worker start-up (spawn + imports on a slow board) before the link wait
EXIT_OK, EXIT_FAILURE = 0, 1
ADOPTED_LIDAR_GRACE_S = 1.0  # after adopting a flight, the LIDAR gets this long before READY goes without it
PICTURES_TIMEOUT_S = 30.0  # a run that ended by itself waits this long for its record's pictures
PICTURES_STOP_MARGIN_S = 0.3
FORCED_EXIT_MARGIN_S = 0.8  # stop_timeout_s + this stays below the 5 s a stop may take


class RunError(Exception):
    """A start-up condition the service cannot meet (no LIDAR readings in time, ...)."""


def make_run_lidar(cfg: Config, vehicle_state: Callable[[], Any], speedup: Callable[[], float] | None = None
                   ) -> LidarDriver:
    """The one place `pathguard run` builds its LIDAR: the configured hardware driver, or for
    ``driver = "sim"`` the simulated LIDAR over ``[lidar] world`` placed at the autopilot's Home
    and seen from the telemetry pose (so a SITL autopilot plus `pathguard run` is a whole bench),
    carried on at ``speedup()`` autopilot seconds per wall second (measured: a simulator runs fast)."""
    from pathguard.service.lidar_factory import make_lidar

    return make_lidar(cfg, vehicle_state, speedup=speedup or 1.0)


def mission_targets(cfg: Config) -> MissionTargets:
    """The TPs of ``[mission] file`` (a MissionFileError names the file and what is wrong)."""
    return MissionTargets.from_mission(load_mission(cfg.resolve(cfg.mission.file)))


class Runner:
    """One service run: ``exit_code = await Runner(cfg, ...).run()``."""

    def __init__(self, cfg: Config, *, config_path: str | None = None, url: str | None = None,
                 notifier: Notifier | None = None, targets: MissionTargets | None = None,
                 stall_s: float | None = None, log_stream: Any = None) -> None:
        self.url_override = url
        self.log_stream = log_stream
        self.cfg = self._with_url(cfg)
        self.config_path = config_path
        self.notifier = notifier or Notifier()
        self.targets = targets or mission_targets(cfg)
        self.stall_s = stall_s
        self.stop = asyncio.Event()
        self.stop_reason: str | None = None
        self.ready_sent = False
        self.failure: str | None = None
        self.daemon: Daemon | None = None
        self.record: FlightRecord | None = None
        self.events: EventLog | None = None
        self.tlog: TlogWriter | None = None
        self.timeline: TimelineRecorder | None = None
        self.event_listeners: list[Callable[[dict[str, Any]], None]] = []  # added to the run's event log
        self.status_listeners: list[Callable[[str], None]] = []  # told each new status, as it is set
        self._stop_deadline: float | None = None  # monotonic: when a requested stop must be over
        self.last_status = ""
        self.worker_pid: int | None = None
        self.autopilot_clock: Any = None  # a simulated LIDAR's measure of the autopilot's speedup
        self._daemon_task: asyncio.Task | None = None
        self._stopper: asyncio.Task | None = None
        self._last_resort: threading.Timer | None = None
        self._started = time.monotonic()
        self._started_utc = datetime.now(UTC)

    def _with_url(self, cfg: Config) -> Config:
        """``cfg`` as this run applies it: ``--connect`` over [autopilot] url, and the telemetry
        rate a simulated LIDAR's pose needs."""
        from pathguard.service.lidar_factory import with_pose_telemetry

        if self.url_override:
            cfg = replace(cfg, autopilot=replace(cfg.autopilot, url=self.url_override))
        return with_pose_telemetry(cfg)

    # ------------------------------------------------------------------ notify helpers
    def status(self, text: str) -> None:
        if text != self.last_status:
            self.last_status = text
            self.notifier.status(text)
            for listener in self.status_listeners:
                listener(text)

    def _healthy(self) -> bool:
        """What the watchdog pings for: the daemon runs (the pings come from its loop, so a stalled
        loop stops them). A sensor outage is not a reason: in flight it is the failsafe's to handle,
        and a restart would only cost the flight its avoidance for seconds."""
        task = self._daemon_task
        return task is not None and not task.done()

    # ------------------------------------------------------------------ signals
    def _install_signals(self, loop: asyncio.AbstractEventLoop) -> list[int]:
        installed = []
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self.request_stop, sig.name)
            installed.append(sig)
        loop.add_signal_handler(signal.SIGHUP, self.reload)
        installed.append(signal.SIGHUP)
        if self.stall_s:
            loop.add_signal_handler(signal.SIGUSR1, self._stall)
            installed.append(signal.SIGUSR1)
        return installed

    def _stall(self) -> None:
        log.warning("test_stall", seconds=self.stall_s)
        time.sleep(self.stall_s or 0.0)  # blocks the loop on purpose: that is the test

    def request_stop(self, reason: str = "stop") -> None:
        """SIGTERM/SIGINT: begin the orderly stop (once)."""
        if self.stop_reason is not None:
            return
        self.stop_reason = reason
        self.notifier.stopping(f"stopping ({reason}): releasing overrides, flushing the flight record")
        self.last_status = "stopping"
        if self.events is not None:
            self.events.emit("stopping", reason=reason)
        self.stop.set()
        self._stop_deadline = time.monotonic() + self.cfg.service.stop_timeout_s
        self._stopper = asyncio.get_running_loop().create_task(self._enforce_stop(), name="stopper")
        # Last resort for a stop that hangs outside Python's reach (a native library's thread):
        # the records are flushed and the process leaves before systemd's SIGKILL.
        self._last_resort = threading.Timer(self.cfg.service.stop_timeout_s + FORCED_EXIT_MARGIN_S, self._force_exit)
        self._last_resort.daemon = True
        self._last_resort.start()

    def _force_exit(self) -> None:
        log.error("stop_forced", timeout_s=self.cfg.service.stop_timeout_s + FORCED_EXIT_MARGIN_S)
        for closing in (self.tlog, self.events, self.timeline):
            with contextlib.suppress(Exception):
                closing.close()
        flush_logs(0.5)
        os._exit(EXIT_OK if self.failure is None else EXIT_FAILURE)

    def close(self) -> None:
        """The process is about to exit on its own: the last-resort timer is not needed."""
        if self._last_resort is not None:
            self._last_resort.cancel()

    async def _enforce_stop(self) -> None:
        """Not yet flying (connecting, waiting for position): nothing to wind down, cancel now.
        Flying: the daemon stops itself; whatever is left after ``stop_timeout_s`` is cancelled."""
        task = self._daemon_task
        if task is None or task.done():
            return
        if self.daemon is None or self.daemon.decision is None:
            task.cancel()
            return
        with contextlib.suppress(TimeoutError, asyncio.CancelledError, Exception):
            await asyncio.wait_for(asyncio.shield(task), self.cfg.service.stop_timeout_s)
        if not task.done():
            log.warning("stop_timeout", timeout_s=self.cfg.service.stop_timeout_s)
            task.cancel()

    def reload(self) -> None:
        """SIGHUP: re-read the config; apply it if valid, keep the old one and report if not."""
        self.notifier.reloading("reloading configuration")
        source = self.config_path or self.cfg.source
        try:
            new = self._with_url(load_config(self.config_path))
        except InputError as exc:
            log.error("config_reload_failed", error=str(exc))
            if self.events is not None:
                self.events.emit("config_reload_failed", source=source, error=str(exc))
            self.notifier.ready(f"configuration reload failed, keeping the previous one: {exc}")
            return
        old = self.cfg
        changed = [name for name in (*LIVE_SECTIONS, *RESTART_SECTIONS) if getattr(new, name) != getattr(old, name)]
        restart = [name for name in RESTART_SECTIONS if name in changed]
        applied = replace(new, **{name: getattr(old, name) for name in RESTART_SECTIONS})
        self.cfg = applied
        configure_logging(applied.log.level, applied.log.format, stream=self.log_stream)
        self._apply_to_daemon(applied)
        if self.events is not None:
            self.events.emit("config_reloaded", source=source, changed=changed, needs_restart=restart)
        note = f"; {', '.join(restart)} apply after a restart" if restart else ""
        self.notifier.ready(f"configuration reloaded from {source}{note}")
        self.last_status = ""

    def _apply_to_daemon(self, cfg: Config) -> None:
        from pathguard.decision.table import DecisionTable

        d = self.daemon
        if d is None:
            return
        d.cfg = cfg
        if d.decision is not None:
            d.decision.cfg = cfg
            d.decision.table = DecisionTable(cfg.avoidance.table)

    # ------------------------------------------------------------------ start-up
    def _on_event(self, event: dict[str, Any]) -> None:
        if event["kind"] == "link_up" and self.daemon is not None and self.daemon.worker is not None:
            self.worker_pid = self.daemon.worker.pid

    def _send_ready(self, what: str) -> None:
        self.ready_sent = True
        self.events.emit("service_ready", waited_for=self.cfg.service.ready_when, what=what)
        self.notifier.ready(what)
        self.last_status = what

    async def _readiness(self) -> None:
        cfg = self.cfg
        when = cfg.service.ready_when
        if when == "config":
            self._send_ready(f"configuration loaded from {cfg.source}")
            return
        try:
            await self.events.wait_for("link_up", timeout=cfg.autopilot.connect_timeout_s + LINK_MARGIN_S)
        except TimeoutError:
            raise RunError(f"no autopilot link on {cfg.autopilot.url} within "
                           f"{cfg.autopilot.connect_timeout_s + LINK_MARGIN_S:g} s") from None
        if when == "link":
            self._send_ready(f"autopilot link up on {cfg.autopilot.url}")
            return
        # The sweep reader starts once the autopilot reports position and home (bounded by
        # [autopilot] ready_timeout_s inside the daemon); from then the sensor has lidar_timeout_s.
        while self.daemon.reader is None:
            await asyncio.sleep(0.05)
        self.status(f"waiting for LIDAR readings ({cfg.lidar.driver})")
        deadline = time.monotonic() + cfg.service.lidar_timeout_s
        adopted_at: float | None = None
        while self.daemon.reader.readings == 0:
            decision = self.daemon.decision
            adopted = decision is not None and decision.adopted is not None and self.daemon.ready.is_set()
            if adopted_at is None and adopted:
                adopted_at = time.monotonic()
            if adopted_at is not None and time.monotonic() - adopted_at > ADOPTED_LIDAR_GRACE_S:
                # A flight in progress was adopted: stopping for want of a sensor would leave it with no
                # avoidance at all; its failsafe answers the silent LIDAR.
                self._send_ready(f"autopilot link up on {cfg.autopilot.url}, flight adopted, lidar NOT delivering")
                return
            if time.monotonic() > deadline:
                raise RunError(f"no LIDAR readings from the {cfg.lidar.driver} driver within "
                               f"{cfg.service.lidar_timeout_s:g} s (set [service] ready_when = 'link' "
                               "to run without a sensor)")
            await asyncio.sleep(0.02)
        self._send_ready(f"autopilot link up on {cfg.autopilot.url}, lidar delivering")

    async def _housekeeping(self) -> None:
        last_rotate = time.monotonic()
        while True:
            await asyncio.sleep(FLUSH_PERIOD_S)
            await asyncio.to_thread(self.events.flush)  # the writer thread writes; this only waits for it
            if time.monotonic() - last_rotate >= ROTATE_PERIOD_S:
                last_rotate = time.monotonic()
                await asyncio.to_thread(self.record.rotate)

    def _autopilot_clock(self) -> Any:
        """The autopilot's clock as this run's link hears it (one for the simulated LIDAR and its faults)."""
        if self.autopilot_clock is None:
            from pathguard.sim.autopilot_clock import AutopilotClock

            self.autopilot_clock = AutopilotClock(
                lambda: self.daemon.vehicle.autopilot_clock if self.daemon and self.daemon.vehicle else None)
        return self.autopilot_clock

    def _world_faults(self, driver: LidarDriver) -> Any:
        """With the simulated LIDAR, the companion faults of its ``[lidar] world`` (LIDAR and planner
        worker): a bench flies them through the service itself (``pathguard bench faults --service``)."""
        cfg = self.cfg
        if cfg.lidar.driver != "sim" or not cfg.lidar.world:
            return None
        from pathguard.sim.faults import CompanionFaults
        from pathguard.sim.scenario import load_scenario

        faults = CompanionFaults(load_scenario(cfg.resolve(cfg.lidar.world)).faults, self.events, driver,
                                 self.daemon, self._autopilot_clock())
        if not faults.specs:
            return None

        async def injected() -> None:
            try:
                await faults.run()
            except Exception as exc:  # a bench's fault must never end the flight it is injected into
                log.error("sim_faults_failed", error=f"{type(exc).__name__}: {exc}")
        return injected()

    # ------------------------------------------------------------------ the run
    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        cfg = self.cfg
        state_dir = state_dir_from_env(cfg.log.state_dir)
        self.record = FlightRecord.open(state_dir, keep=cfg.log.records_keep, max_total_mb=cfg.log.record_max_mb)
        self.tlog = TlogWriter(self.record.tlog_path)
        self.events = EventLog(self.record.events_path)
        self.timeline = TimelineRecorder(self.record.timeline_path)
        self.events.listeners.extend([self._on_event, *self.event_listeners])
        self.events.emit("run_started", config=cfg.source, url=cfg.autopilot.url, lidar=cfg.lidar.driver,
                         ready_when=cfg.service.ready_when, record=str(self.record.folder), pid=os.getpid())
        installed = self._install_signals(loop)
        helpers: list[asyncio.Task] = []
        try:
            driver = make_run_lidar(cfg, lambda: self.daemon.vehicle.state if self.daemon and self.daemon.vehicle
                                    else None, self._autopilot_clock().rate_now if cfg.lidar.driver == "sim" else None)
            self.daemon = Daemon(cfg, targets=self.targets, driver=driver, events=self.events, url=cfg.autopilot.url,
                                 autostart=cfg.service.start_mission, status=self.status,
                                 state_path=state_dir / FLIGHT_STATE_FILE, timeline=self.timeline,
                                 tlog=self.tlog)
            self._daemon_task = loop.create_task(self.daemon.run(self.stop), name="daemon")
            ready = loop.create_task(self._readiness(), name="readiness")
            helpers = [ready,
                       loop.create_task(watchdog_task(self.notifier, self._healthy,
                                                      self.notifier.watchdog_interval_s()), name="watchdog"),
                       loop.create_task(self._housekeeping(), name="housekeeping")]
            if (faults := self._world_faults(driver)) is not None:
                helpers.append(loop.create_task(faults, name="sim-faults"))
            await asyncio.wait({self._daemon_task, ready}, return_when=asyncio.FIRST_COMPLETED)
            if ready.done() and not ready.cancelled() and ready.exception() is not None:
                self.failure = str(ready.exception())
                log.error("service_not_ready", error=self.failure)
                self.request_stop("not ready")
            with contextlib.suppress(asyncio.CancelledError):
                await asyncio.wait({self._daemon_task})
            return self._finish()
        finally:
            for task in (*helpers, self._stopper):
                if task is not None:
                    task.cancel()
            for task in helpers:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
            for sig in installed:
                loop.remove_signal_handler(sig)
            self._close_record()

    def _finish(self) -> int:
        task = self._daemon_task
        error = None if task.cancelled() else task.exception()
        error = first_cause(error) if error is not None else None
        if error is not None and self.failure is None:
            self.failure = f"{type(error).__name__}: {error}"
            log.error("daemon_failed", error=self.failure)
        completed = bool(self.daemon.decision is not None and self.daemon.decision.completed.is_set())
        if self.failure is not None:
            self.events.emit("run_failed", error=self.failure)
            self.notifier.status(f"failed: {self.failure}")
            code = EXIT_FAILURE
        else:
            self.notifier.status("mission complete" if completed and self.stop_reason is None
                                 else f"stopped ({self.stop_reason})")
            code = EXIT_OK
        self.events.emit("run_stopped", reason=self.stop_reason or ("completed" if completed else "ended"),
                         exit_code=code, completed=completed)
        self.exit_code = code
        return code

    def summary(self) -> dict[str, Any]:
        d = self.daemon.decision if self.daemon is not None else None
        return {
            "mode": "run",
            "started_utc": self._started_utc.isoformat(),
            "duration_s": round(time.monotonic() - self._started, 2),
            "config": self.cfg.source,
            "url": self.cfg.autopilot.url,
            "lidar": self.cfg.lidar.driver,
            "ready": self.ready_sent,
            "stop_reason": self.stop_reason,
            "failure": self.failure,
            "exit_code": getattr(self, "exit_code", None),
            "completed": bool(d is not None and d.completed.is_set()),
            **(d.summary() if d is not None else {}),
            "tlog_packets": self.tlog.packets if self.tlog is not None else 0,
            "event_write_errors": self.events.write_errors if self.events is not None else 0,
            "events": dict(self.events.counts) if self.events is not None else {},
        }

    def _close_record(self) -> None:
        if self.record is None:
            return
        with contextlib.suppress(Exception):
            self.record.write_summary(self.summary())
        for closing in (self.tlog, self.events, self.timeline):
            if closing is not None:
                with contextlib.suppress(Exception):
                    closing.close()
        self._draw_pictures()
        log.info("flight_record_closed", folder=str(self.record.folder),
                 tlog_packets=self.tlog.packets if self.tlog else 0)

    def _draw_pictures(self) -> None:
        """route.png and timeline.png in the record, by a thread given what is left of a stop's time
        (a signalled stop must still end before systemd's SIGKILL); unfinished, `pathguard review` draws them."""
        from pathguard.report.review import draw_record

        folder = self.record.folder
        budget = (PICTURES_TIMEOUT_S if self._stop_deadline is None
                  else self._stop_deadline - time.monotonic() - PICTURES_STOP_MARGIN_S)
        if budget <= 0:
            log.info("pictures_deferred", folder=str(folder), hint=f"pathguard review {folder}")
            return
        errors: list[BaseException] = []

        def draw() -> None:
            try:
                draw_record(folder)
            except BaseException as exc:  # reported below; a picture never fails the run
                errors.append(exc)

        thread = threading.Thread(target=draw, name="pictures", daemon=True)
        thread.start()
        thread.join(budget)
        if thread.is_alive():
            log.info("pictures_deferred", folder=str(folder), hint=f"pathguard review {folder}")
        elif errors:
            log.error("pictures_failed", folder=str(folder), error=f"{type(errors[0]).__name__}: {errors[0]}")
