"""Who flies the aircraft: pathguard, a pilot, or the autopilot after a reboot.

A mode pathguard did not command (FBWA, a LOITER a pilot chose, ...) out of AUTO or GUIDED is a
pilot's takeover: pathguard stands down (no reroute, upload or mode command) until AUTO is
selected again. Not a takeover: the RTL our mission's NAV_RETURN_TO_LAUNCH put it in, a LOITER the
link chose after a failed upload, and the boot mode of an autopilot that rebooted. Link losses,
reboots and the link's mission re-verifications are told into the event log here too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from pathguard.link.state import PlaneMode, VehicleState, mode_name

PILOT_MODES = frozenset({PlaneMode.MANUAL, PlaneMode.STABILIZE, PlaneMode.TRAINING, PlaneMode.ACRO,
                         PlaneMode.FBWA, PlaneMode.FBWB, PlaneMode.CRUISE, PlaneMode.AUTOTUNE, PlaneMode.CIRCLE,
                         PlaneMode.LOITER, PlaneMode.RTL, PlaneMode.TAKEOFF})
MIN_FLYING_ALT_M = 5.0  # below this the aircraft is taking off or landing: nothing to avoid


class ModeArbiter:
    """``standing_down`` while a pilot flies; ``flying(s)`` while avoidance is pathguard's to do.

    ``take_over()`` is called when control leaves pathguard (a pilot, a reboot): the decision task
    drops the flow and manoeuvre in force. ``remaining()`` is the tour's TPs still to pass."""

    def __init__(self, mission: Any, vehicle: Any, events: Any, remaining: Callable[[], list[int]],
                 take_over: Callable[[], None]) -> None:
        self.mission = mission
        self.vehicle = vehicle
        self.events = events
        self.remaining = remaining
        self.take_over = take_over
        self.standing_down = False
        self.reboot_resume: int | None = None  # after an autopilot reboot: the item to resume AUTO at
        self.last_mode: int | None = None
        self.mission_rtl = False  # in RTL because our mission's NAV_RETURN_TO_LAUNCH put it there
        self._link_ok_seen: bool | None = None
        self._recoveries_seen = 0
        self._reboots_seen = 0

    def on_state(self, s: VehicleState) -> None:
        self._on_link(s)
        if s.custom_mode != self.last_mode:
            self._on_mode(self.last_mode, s.custom_mode)
            self.last_mode = s.custom_mode

    def adopt(self, mode: int | None) -> bool:
        """A flight taken over at start-up in ``mode``: a pilot's mode is a stand-down, as after any
        takeover (True). RTL and LOITER may be pathguard's own (its mission's end, its failsafe)."""
        self.last_mode = mode
        if mode in PILOT_MODES and mode not in (PlaneMode.RTL, PlaneMode.LOITER):
            self.standing_down = True
            self.events.emit("stand_down", mode=mode_name(mode))
        return self.standing_down

    def flying(self, s: VehicleState) -> bool:
        """Is avoidance pathguard's to do now: our plan, armed, airborne, in a mode that flies it?"""
        # The mission's own RTL home (every TP visited) is still our flight: an obstacle on the way is avoided.
        modes = (PlaneMode.AUTO, PlaneMode.GUIDED, PlaneMode.RTL) if self.mission_rtl else (
            PlaneMode.AUTO, PlaneMode.GUIDED)
        if self.mission.link_loitered():  # parked by a failed upload, not by a pilot: still our flight
            modes = (*modes, PlaneMode.LOITER)
        return (not self.standing_down and self.mission.plan is not None and s.armed and s.position_valid
                and math.isfinite(s.e_m) and s.custom_mode in modes and s.alt_rel_m > MIN_FLYING_ALT_M)

    def _on_link(self, s: VehicleState) -> None:
        if self._link_ok_seen is not None and s.link_ok != self._link_ok_seen:
            self.events.emit("link_restored" if s.link_ok else "link_lost", age_s=round(min(s.link_age_s, 1e6), 2))
        self._link_ok_seen = s.link_ok
        reboots = getattr(self.vehicle, "reboots", 0)
        if reboots != self._reboots_seen:
            self._reboots_seen = reboots
            self.reboot_resume = self.mission.auto_seq if self.mission.plan is not None and self.remaining() else None
            self.take_over()
            self.standing_down = False  # a mode the reboot chose is no pilot's
            self.events.emit("autopilot_reboot", resume_seq=self.reboot_resume)
        recoveries = getattr(self.vehicle, "recoveries", ())
        for r in recoveries[self._recoveries_seen:]:
            self.events.emit("mission_reverified", **r)
        self._recoveries_seen = len(recoveries)

    def _on_mode(self, before: int | None, after: int | None) -> None:
        if after is None:
            return
        ours = after in (self.mission.commanded_mode, self.vehicle.commanded_mode)
        self.events.emit("mode", mode=mode_name(after), by="pathguard" if ours else "other")
        if self.reboot_resume is not None and after != PlaneMode.AUTO:
            return  # the autopilot came back in its boot mode: no pilot took over
        if after == PlaneMode.AUTO and self.standing_down:
            self.standing_down = False
            self.events.emit("resume", reason="AUTO re-entered")
            return
        # NAV_RETURN_TO_LAUNCH switches ArduPlane to RTL: at our mission's last legs the RTL is the mission's.
        plan = self.mission.plan
        self.mission_rtl = after == PlaneMode.RTL and (not self.remaining() or (
            plan is not None and self.mission.auto_seq is not None and self.mission.auto_seq >= len(plan.legs) - 1))
        if (after in PILOT_MODES and not ours and not self.mission_rtl
                and before in (PlaneMode.AUTO, PlaneMode.GUIDED) and not self.standing_down):
            self.standing_down = True
            self.take_over()
            self.events.emit("stand_down", mode=PlaneMode(after).name)
