"""`pathguard bench faults --service`: the fault matrix flown through `pathguard run` itself.

Per fault: the built-in autopilot in this process (its own thread, MAVLink on loopback UDP) and
`pathguard run` as a child process, started as systemd starts it (``start_mission = true``, READY
once the LIDAR delivers), with the simulated LIDAR over the fault scenario. The autopilot's faults
(link drop, NACKs, reboot, a pilot's mode change) are injected here on the run's own events, read
from its flight record as it writes them; the companion's (LIDAR, planner worker) are injected by
the run's process itself (``[lidar] world``'s faults). Collisions are counted from the autopilot's
true track. The row is judged by the same rules as the in-process matrix, on the run's events and
its ``summary.json``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pathguard.bench.faults import FAULTS_DIR, Case, case_folder, fault_row
from pathguard.configuration import Config, render_config
from pathguard.logs import get_logger
from pathguard.report.events import EventLog
from pathguard.service.sim_flight import ClearanceWatch, flight_config, free_udp_port, write_scenario_mission
from pathguard.sim.autopilot import SimAutopilot
from pathguard.sim.faults import COMPANION_FAULTS, TRIGGER_TIMEOUT_S, TRIGGERS, apply_autopilot_fault
from pathguard.sim.scenario import Scenario, load_scenario

log = get_logger("bench_faults_service")

TAIL_POLL_S = 0.01  # the run's events.jsonl is read this often (its writer flushes every batch)
SAMPLE_S = 0.02  # the true track's sampling period (wall)
START_S = 60.0  # the run's start-up (planner worker, link, first LIDAR readings), wall
STOP_S = 15.0  # after the flight: the run's orderly stop and its record's pictures
AUTO_MODE = 10


def service_config(base: Config, scenario: Scenario, scenario_path: Path, folder: Path, url: str,
                   failsafe: str | None) -> Path:
    """The config file `pathguard run` flies the scenario with: the in-process flight's, as a service."""
    cfg = flight_config(base, scenario, url, 0)
    mission = write_scenario_mission(scenario, folder / f"{scenario_path.stem}.waypoints")
    cfg = replace(cfg, mission=replace(cfg.mission, file=str(mission)),
                  lidar=replace(cfg.lidar, world=str(scenario_path)),
                  service=replace(cfg.service, start_mission=True, ready_when="lidar"),
                  log=replace(cfg.log, state_dir=str(folder / "state")))
    if failsafe:
        cfg = replace(cfg, avoidance=replace(cfg.avoidance, lidar_failsafe=failsafe))
    path = folder / "pathguard.toml"
    path.write_text(render_config(cfg))
    return path


class RecordTail:
    """The run's events, read from its record's events.jsonl as they are written and told again to
    ``mirror`` (stamped with this process's autopilot clock, ``sim_t_s``; the run's ``t_s`` kept as ``run_t_s``)."""

    def __init__(self, state_dir: Path, mirror: EventLog) -> None:
        self.records = state_dir / "records"
        self.mirror = mirror
        self.bad_lines = 0

    async def run(self) -> None:
        path = await self._events_file()
        offset, partial = 0, b""
        while True:
            with path.open("rb") as f:
                f.seek(offset)
                chunk = f.read()
            offset += len(chunk)
            *lines, partial = (partial + chunk).split(b"\n")
            for line in lines:
                self._tell(line)
            await asyncio.sleep(TAIL_POLL_S)

    async def _events_file(self) -> Path:
        while True:
            found = sorted(self.records.glob("*/events.jsonl")) if self.records.is_dir() else []
            if found:
                return found[-1]
            await asyncio.sleep(TAIL_POLL_S)

    def _tell(self, line: bytes) -> None:
        try:
            event = json.loads(line)
            kind = event.pop("kind")
        except (ValueError, KeyError, AttributeError):
            self.bad_lines += 1
            return
        event["run_t_s"] = event.pop("t_s", None)
        event.pop("sim_t_s", None)
        self.mirror.emit(kind, **event)


async def _sample_truth(sim: SimAutopilot, clearance: ClearanceWatch) -> None:
    last: np.ndarray | None = None
    while True:
        await asyncio.sleep(SAMPLE_S)
        t = sim.truth
        if not t.armed:
            continue
        here = np.array([t.e_m, t.n_m, t.alt_rel_m])
        clearance.record(here, last)
        last = here


async def _autopilot_fault(spec: Any, sim: SimAutopilot, mirror: EventLog, speedup: float) -> None:
    if spec.trigger is not None:
        await mirror.wait_for(TRIGGERS[spec.trigger], timeout=TRIGGER_TIMEOUT_S)
        await asyncio.sleep(spec.delay_s / speedup)
    else:
        while sim.sim_time_s < spec.at_s:
            await asyncio.sleep(0.01)
    apply_autopilot_fault(spec, sim)
    mirror.emit("fault_injected", fault=spec.kind, duration_s=spec.duration_s, by="bench")


async def _pilot_back_to_auto(sim: SimAutopilot, mirror: EventLog, after_s: float) -> None:
    await mirror.wait_for("stand_down", timeout=TRIGGER_TIMEOUT_S)
    await asyncio.sleep(after_s)
    sim.set_mode(AUTO_MODE)


def flight_timeout_s(scenario: Scenario, speedup: float) -> float:
    """Wall time the flight may take: three times its tour at cruise speed, at the speedup, plus start-up."""
    enu = np.array([(0.0, 0.0)] + [tuple(p[:2]) for p in scenario.tp_enu()] + [(0.0, 0.0)])
    tour_m = float(np.hypot(*np.diff(enu, axis=0).T).sum())
    return START_S + 3.0 * tour_m / scenario.vehicle.cruise_m_s / speedup


def _folder(keep: Path | None) -> contextlib.AbstractContextManager[str]:
    if keep is None:
        return tempfile.TemporaryDirectory(prefix="pathguard-faults-")
    shutil.rmtree(keep, ignore_errors=True)
    keep.mkdir(parents=True)
    return contextlib.nullcontext(str(keep))


async def fly_service(case: Case, base: Config, speedup: float, out: Path | None = None) -> dict[str, Any]:
    """One fault flown through `pathguard run`: its row of the matrix (``out``: keep its folder there)."""
    scenario_path = (FAULTS_DIR / f"{case.scenario}.toml").resolve()
    scenario = load_scenario(scenario_path)
    wall0 = time.monotonic()
    with _folder(case_folder(out, case)) as tmp:
        folder = Path(tmp)
        port = free_udp_port()
        config = service_config(base, scenario, scenario_path, folder, f"udpin://127.0.0.1:{port}", case.failsafe)
        sim = SimAutopilot(f"udpout:127.0.0.1:{port}", scenario=scenario, speedup=speedup, warmup_s=0.5, seed=0)
        sim.start()
        mirror = EventLog(clock=lambda: sim.sim_time_s)
        clearance = ClearanceWatch(scenario.make_world(), lambda: mirror)
        code: int | None = None
        try:
            code = await _run_beside(case, scenario, config, folder, sim, mirror, clearance, speedup)
        finally:
            await asyncio.to_thread(sim.stop)
        summary = _run_summary(folder / "state")
    summary["collisions"] = clearance.collisions
    summary["min_clearance_m"] = round(clearance.min_m, 2) if np.isfinite(clearance.min_m) else None
    visited = len(summary.get("tps_visited", ())) == summary.get("tps_planned", -1)
    summary["completed"] = bool(code == 0 and summary.get("completed") and visited and clearance.collisions == 0)
    summary.setdefault("reroutes", 0)
    summary.setdefault("replans", 0)
    row = fault_row(case, list(mirror.events), summary, code == 0 and bool(summary.get("home_reached")), wall0)
    row.update(exit_code=code, collisions=clearance.collisions, min_clearance_m=summary["min_clearance_m"],
               sim_time_s=round(sim.sim_time_s, 1))
    return row


async def _run_beside(case: Case, scenario: Scenario, config: Path, folder: Path, sim: SimAutopilot,
                      mirror: EventLog, clearance: ClearanceWatch, speedup: float) -> int | None:
    """`pathguard run` on ``config`` beside the autopilot until it ends: its exit code (None: killed)."""
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")}
    with (folder / "run.log").open("wb") as out:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "pathguard", "run", "--config", str(config), env=env, stdout=out,
            stderr=asyncio.subprocess.STDOUT, cwd=folder)
    tail = RecordTail(folder / "state", mirror)
    helpers = [asyncio.create_task(tail.run(), name="record-tail"),
               asyncio.create_task(_sample_truth(sim, clearance), name="truth")]
    helpers += [asyncio.create_task(_autopilot_fault(spec, sim, mirror, speedup), name=f"fault-{spec.kind}")
                for spec in scenario.faults if spec.kind not in COMPANION_FAULTS]
    if case.pilot_auto_after_s is not None:
        helpers.append(asyncio.create_task(_pilot_back_to_auto(sim, mirror, case.pilot_auto_after_s)))
    try:
        return await asyncio.wait_for(proc.wait(), flight_timeout_s(scenario, speedup) + STOP_S)
    except TimeoutError:
        log.warning("service_run_timeout", fault=case.name)
        return None
    finally:
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
            await proc.wait()
        await asyncio.sleep(5 * TAIL_POLL_S)  # the record's last lines
        for task in helpers:
            task.cancel()
        for task in helpers:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task


def _run_summary(state_dir: Path) -> dict[str, Any]:
    found = sorted((state_dir / "records").glob("*/summary.json"))
    if not found:
        return {}
    try:
        return json.loads(found[-1].read_text())
    except ValueError:
        return {}
