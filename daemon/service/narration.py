"""What the daemon does, told to the ground station as STATUSTEXT lines, as it does it.

A pilot watching Mission Planner, QGroundControl or MAVProxy sees `pathguard: reroute left to
TP11` beside ArduPlane's own `Reached waypoint #3`. Lines are queued from the event log (bounded:
the newest win) and sent by one task, so a burst of events never blocks the decision path.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import deque
from typing import Any

from pathguard.report.events import EventLog

MAX_QUEUED = 20
SETTLE_S = 0.02  # lines wait this long after their event: the reflex command goes first


def narration(event: dict[str, Any]) -> str | None:
    """The STATUSTEXT a ground station shows for a daemon event (None: not worth a line)."""
    match event["kind"]:
        case "mission_started":
            return "pathguard: mission started"
        case "obstacle":
            return f"pathguard: obstacle {event['sector']} {event['range_m']:.0f} m"
        case "reroute":
            return f"pathguard: reroute {event['side']} to {event['next_tp']}"
        case "climb":
            return f"pathguard: climb {event['gain_m']:.0f} m"
        case "tp_aim_moved":
            return (f"pathguard: {event['tp']} {event['tp_clearance_m']:.0f} m from obstacle, "
                    f"passing {event['aim_clearance_m']:.0f} m off")
        case "sga_active":
            return "pathguard: replanned route active"
        case "stand_down":
            return f"pathguard: pilot has control ({event['mode']}), standing by"
        case "home_reached":
            return f"pathguard: home, {event['tps_visited']} TPs visited"
    return None


class Narrator:
    """Sends the narration of ``events`` through ``vehicle.statustext`` while ``run()`` runs."""

    def __init__(self, events: EventLog, vehicle: Any) -> None:
        self.vehicle = vehicle
        self.sent = 0
        self._queue: deque[str] = deque(maxlen=MAX_QUEUED)
        self._pending = asyncio.Event()
        self._events = events
        events.listeners.append(self._on_event)

    def _on_event(self, event: dict[str, Any]) -> None:
        text = narration(event)
        if text is not None:
            self._queue.append(text)
            self._pending.set()

    async def run(self) -> None:
        try:
            while True:
                await self._pending.wait()
                await asyncio.sleep(SETTLE_S)  # the ground station can wait; the aircraft cannot
                self._pending.clear()
                await self._flush()
        finally:
            # The last lines (home reached) come as the flight ends: sent before the task goes.
            with contextlib.suppress(Exception):
                await self._flush()
            with contextlib.suppress(ValueError):
                self._events.listeners.remove(self._on_event)

    async def _flush(self) -> None:
        while self._queue:
            text = self._queue.popleft()
            with contextlib.suppress(Exception):  # a lost line must not stop the flight
                await self.vehicle.statustext(text)
                self.sent += 1
