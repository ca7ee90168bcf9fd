"""The LIDAR failsafe: a sensor outage in flight takes ``avoidance.lidar_failsafe`` and undoes it
when readings return.

``continue_raised`` flies the mission on, raised by ``failsafe_raise_m`` (nothing can be seen, so
the aircraft goes where nothing is); ``loiter`` and ``rtl`` switch mode. An outage counts once it
lasts FAILSAFE_CONFIRM_S in the sensor's clock and FAILSAFE_CONFIRM_WALL_S in wall time: against a
simulator running K times faster, an event-loop hiccup of a few milliseconds is no sensor outage.
The ground station is told both ways.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from typing import Any

from pathguard.configuration import Config
from pathguard.decision.mission_owner import MissionOwner
from pathguard.link.state import PlaneMode, VehicleState
from pathguard.report.events import EventLog

FAILSAFE_CONFIRM_S = 1.0  # LIDAR unhealthy this long (reading clock) before the failsafe: one late batch is no outage
FAILSAFE_CONFIRM_WALL_S = 0.3  # ... and this long in wall time


class LidarFailsafe:
    def __init__(self, cfg: Config, mission: MissionOwner, vehicle: Any, events: EventLog,
                 reading_clock: Callable[[], float]) -> None:
        self.cfg = cfg
        self.mission = mission
        self.vehicle = vehicle
        self.events = events
        self.reading_clock = reading_clock
        self.action: str | None = None  # the failsafe in force, if any
        self.count = 0
        self._unhealthy_since: tuple[float, float] | None = None  # (reading clock, wall) it went unhealthy

    async def check(self, sweep: Any, s: VehicleState, *, flying: bool, standing_down: bool,
                    tps_remain: bool) -> None:
        """One look at the sensor's health (the decision task's tick)."""
        healthy = sweep.healthy
        now, wall = self.reading_clock(), time.monotonic()
        self._unhealthy_since = None if healthy else (self._unhealthy_since or (now, wall))
        confirmed = (not (healthy or standing_down) and now - self._unhealthy_since[0] >= FAILSAFE_CONFIRM_S
                     and wall - self._unhealthy_since[1] >= FAILSAFE_CONFIRM_WALL_S)
        if confirmed and self.action is None and flying:
            self.action = self.cfg.avoidance.lidar_failsafe
            self.count += 1
            health = sweep.health
            self.events.emit("failsafe", cause="lidar_unhealthy", action=self.action, connected=health.connected,
                             unhealthy_sectors=list(health.unhealthy_sectors))
            with contextlib.suppress(Exception):
                await self.vehicle.statustext(f"pathguard: LIDAR unhealthy, {self.action.replace('_', ' ')}", 4)
            await self._apply()
        elif healthy and self.action is not None and not standing_down:
            action, self.action = self.action, None
            self.events.emit("failsafe_cleared", cause="lidar_unhealthy", action=action)
            with contextlib.suppress(Exception):
                await self.vehicle.statustext("pathguard: LIDAR healthy again, resuming", 6)
            if action == "continue_raised" and self.mission.plan is not None:
                await self.mission.fly_at(self.cfg.mission.cruise_alt_m, "failsafe_cleared")
            elif action in ("loiter", "rtl") and self.mission.plan is not None and tps_remain:
                await self.mission.resume_auto(s.mission_current or 1)

    async def _apply(self) -> None:
        if self.action == "continue_raised":
            await self.mission.fly_at(self.raised_alt_m, "failsafe")
        elif self.action == "loiter":
            await self.mission.set_mode(PlaneMode.LOITER)
        elif self.action == "rtl":
            await self.mission.set_mode(PlaneMode.RTL)

    @property
    def raised_alt_m(self) -> float:
        return self.cfg.mission.cruise_alt_m + self.cfg.avoidance.failsafe_raise_m
