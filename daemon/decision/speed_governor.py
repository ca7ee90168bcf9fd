"""Never outrun the sensor: fly at the airspeed whose turn the sensor's range can still give.

ArduCopter's AC_Avoid limits speed by the distance to obstacles; a wing cannot stop, so pathguard
limits it by the distance the LIDAR sees. The limit is DO_CHANGE_SPEED (accepted in AUTO and GUIDED
only, inside [AIRSPEED_MIN, AIRSPEED_MAX]); ArduPlane forgets it on every mode change (Mode::enter),
so it is sent again on each entry to AUTO or GUIDED, and cruise is restored (-2) when the flight ends.
"""

from __future__ import annotations

import asyncio
from typing import Any

from pathguard.aircraft import SpeedPlan, speed_plan
from pathguard.link.errors import LinkError
from pathguard.link.state import PlaneMode, mode_name
from pathguard.logs import get_logger

log = get_logger("decision.speed")

GOVERNED_MODES = frozenset({PlaneMode.AUTO, PlaneMode.GUIDED})
RETRY_S = 1.0  # wall seconds between attempts when the autopilot refused
USABLE_RANGE = 0.95  # of the sensor's maximum range: the last metres go to debounce and noise


class SpeedGovernor:
    """``plan`` is computed from the aircraft the autopilot reported; ``run()`` keeps it in force."""

    def __init__(self, vehicle: Any, cfg: Any, events: Any) -> None:
        self.vehicle = vehicle
        self.events = events
        self.plan: SpeedPlan = speed_plan(vehicle.aircraft, cfg.lidar.max_range_m * USABLE_RANGE,
                                          cfg.avoidance.safety_radius_m)
        self.sent = 0
        self._applied_mode: int | None = None  # the mode in which the limit was last accepted

    async def run(self) -> None:
        if self.plan.target_m_s is None:
            return
        async for s in self.vehicle.states():
            if not s.armed or s.custom_mode not in GOVERNED_MODES:
                self._applied_mode = None
                continue
            if s.custom_mode == self._applied_mode:
                continue
            try:
                await self.vehicle.change_speed(self.plan.target_m_s)
            except (LinkError, TimeoutError) as exc:
                log.warning("speed_limit_refused", error=str(exc), retry_s=RETRY_S)
                await asyncio.sleep(RETRY_S)
                continue
            self._applied_mode = s.custom_mode
            self.sent += 1
            self.events.emit("speed_limit", airspeed_m_s=self.plan.target_m_s, mode=mode_name(s.custom_mode))

    async def restore(self) -> None:
        """Cruise again (the flight is over, or pathguard stops). Outside AUTO and GUIDED the mode change
        that took the aircraft there has restored it already (and DO_CHANGE_SPEED would be refused)."""
        if self.plan.target_m_s is None or not self.sent:
            return
        mode = self.vehicle.state.custom_mode
        by = "mode change"
        if mode in GOVERNED_MODES:
            try:
                await self.vehicle.change_speed(None)
            except (LinkError, TimeoutError) as exc:
                log.warning("speed_restore_failed", error=str(exc))
                return
            by = "DO_CHANGE_SPEED -2"
        self.events.emit("speed_restored", airspeed_m_s=self.plan.cruise_m_s, by=by, mode=mode_name(mode))
