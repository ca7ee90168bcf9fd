"""A scenario's ``[[fault]]``s applied: the autopilot's (link, uploads, reboot, mode) to the built-in
autopilot, the companion's (LIDAR, planner worker) to the simulated LIDAR and the daemon.

``CompanionFaults`` injects the companion's faults inside `pathguard run` when its LIDAR is the
simulated one over ``[lidar] world``: the service's own process then meets the faults the
in-process simulator meets, on the same triggers. Delays are counted on the autopilot's clock
(``Vehicle.autopilot_clock``, which a simulator runs faster than wall time); LIDAR durations are
turned into the run's wall clock at the rate that clock is measured to run.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.logs import get_logger
from pathguard.sim.autopilot_clock import CLOCK_POLL_S, AutopilotClock

log = get_logger("sim_faults")

# Faults whose hooks are on the companion's side (the LIDAR, the worker): injected against any
# autopilot, ArduPlane SITL included. The others need the built-in autopilot's hooks.
COMPANION_FAULTS = frozenset({"lidar_stale", "lidar_disconnect", "lidar_garbage", "lidar_spike", "worker_kill",
                              "worker_hang", "worker_slow"})
TRIGGERS = {"takeoff": "mission_started", "mission_start": "mission_started", "first_detection": "obstacle",
            "first_reroute": "reroute", "first_replan": "replan_requested", "first_upload": "upload"}
UPLOAD_RESULTS = {"error": mavlink.MAV_MISSION_ERROR, "denied": mavlink.MAV_MISSION_DENIED,
                  "invalid": mavlink.MAV_MISSION_INVALID, "no_space": mavlink.MAV_MISSION_NO_SPACE, "timeout": None}
TRIGGER_TIMEOUT_S = 3600.0


def apply_autopilot_fault(spec: Any, sim: Any) -> None:
    """One autopilot-side fault on the built-in autopilot (``SimAutopilot``)."""
    match spec.kind:
        case "link_drop":
            sim.set_link_silent(spec.duration_s or 0.0)  # wall seconds: the link's timeouts are wall time
        case "upload_reject":
            sim.reject_mission_item(spec.seq if spec.seq is not None else 1, UPLOAD_RESULTS[spec.result], spec.count)
        case "autopilot_reboot":
            sim.reboot()
        case "mode_override":
            sim.set_mode(spec.mode_number)
        case _:
            raise ValueError(f"{spec.kind!r} is not an autopilot fault")


def apply_companion_fault(spec: Any, lidar: Any, daemon: Any, *, lidar_s_per_sim_s: float = 1.0,
                          wall_s_per_sim_s: float = 1.0) -> None:
    """One companion-side fault. A LIDAR duration (simulated seconds) lasts ``lidar_s_per_sim_s`` times as
    long in the LIDAR's own clock (1 when that clock is the simulator's); ``worker_slow`` (simulated
    seconds: the flight must meet what it is held for) is turned into the worker's wall time.
    ``worker_hang`` is wall time as it is given: what it must outlast is the daemon's wall-clock timeout."""
    duration = spec.duration_s or 0.0
    match spec.kind:
        case "lidar_stale":
            lidar.stale(duration * lidar_s_per_sim_s)
        case "lidar_disconnect":
            lidar.disconnect(duration * lidar_s_per_sim_s)
        case "lidar_garbage":
            lidar.garbage(spec.ratio, duration * lidar_s_per_sim_s)
        case "lidar_spike":
            lidar.spike(spec.range_m, spec.count, spec.sector)
        case "worker_kill":
            daemon.worker.kill_next_job = True  # SIGKILLed with its next job in hand, as the OOM killer would
        case "worker_hang":
            daemon.decision.worker_hang_s = duration
        case "worker_slow":
            daemon.decision.worker_slow_s = duration * wall_s_per_sim_s
        case _:
            raise ValueError(f"{spec.kind!r} is not a companion fault")


class CompanionFaults:
    """The companion's faults of a simulated world, injected into the daemon that flies it."""

    def __init__(self, specs: Sequence[Any], events: Any, lidar: Any, daemon: Any, clock: AutopilotClock) -> None:
        self.specs = [s for s in specs if s.kind in COMPANION_FAULTS]
        self.events = events
        self.lidar = lidar
        self.daemon = daemon
        self.clock = clock

    async def run(self) -> None:
        if not self.specs:
            return
        log.warning("sim_faults_armed", kinds=[s.kind for s in self.specs])
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._keep_measuring())
            for spec in self.specs:
                tg.create_task(self._one(spec))

    async def _keep_measuring(self) -> None:
        while True:
            self.clock.now_s()
            await asyncio.sleep(CLOCK_POLL_S)

    async def _one(self, spec: Any) -> None:
        if spec.trigger is not None:
            await self.events.wait_for(TRIGGERS[spec.trigger], timeout=TRIGGER_TIMEOUT_S)
            await self.clock.wait_until(0.0)
            await self.clock.wait_until(self.clock.now_s() + spec.delay_s)
        else:
            await self.clock.wait_until(spec.at_s)
        rate = self.clock.rate()
        apply_companion_fault(spec, self.lidar, self.daemon, lidar_s_per_sim_s=1.0 / rate, wall_s_per_sim_s=1.0 / rate)
        self.events.emit("fault_injected", fault=spec.kind, autopilot_t_s=round(self.clock.now_s() or 0.0, 2),
                         duration_s=spec.duration_s, autopilot_rate=round(rate, 2))
