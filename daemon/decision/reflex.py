"""The reflex: Table 1's manoeuvre on the wire the moment a sweep shows the heading blocked.

``guided`` actuation repositions (GUIDED) to the reroute's first temporary TP or climbs there. GUIDED
flies a reposition as a loiter round the point (Plane::update_loiter, never a straight leg): with the
default WP_LOITER_RAD (80 m on SITL's plane) a point 90 m off to the side is already on the circle and
the aircraft hardly banks (seen on SITL: 1.3 degrees for 0.7 s), so the reposition asks for the
aircraft's own tightest circle, turning the way the point lies;
``rc_override`` holds Table 1's surface deflections for REFLEX_S (throttle as a change on the
throttle flown). Its latency counts from the reading to the moment the command's bytes left for
the autopilot; nothing else (event writing, NN planning) runs before they have left, for at most
REFLEX_WIRE_WAIT_S.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pathguard.configuration import Config
from pathguard.decision.mission_owner import MissionOwner
from pathguard.decision.reroute import side_of
from pathguard.decision.table import Row
from pathguard.link.surfaces import SurfaceCommand, throttle_after_change
from pathguard.planning.flown import TurnFirst

REFLEX_S = 1.5  # how long Table 1's surface deflections are held in rc_override actuation
REFLEX_WIRE_WAIT_S = 0.005  # the most the NN planning waits for the reflex command to leave


class Reflex:
    def __init__(self, cfg: Config, vehicle: Any, mission: MissionOwner, latencies: list[float]) -> None:
        self.cfg = cfg
        self.vehicle = vehicle
        self.mission = mission
        self.latencies = latencies  # reading -> command on the wire, seconds
        self._holds: set[asyncio.Task] = set()  # surface overrides being held

    @property
    def _message(self) -> str:
        return "RC_CHANNELS_OVERRIDE" if self.cfg.avoidance.actuation == "rc_override" else "COMMAND_INT"

    async def start(self, row: Row, target_xy: np.ndarray, alt_rel_m: float, t_reading: float,
                    then: Callable[[], None], *, circle: TurnFirst | None = None) -> asyncio.Task:
        """Start the manoeuvre and yield until its command is on the wire; ``then`` runs after (the
        events held back for it). The task finishes when the command is acknowledged (or held).
        ``circle``: a turn's GUIDED reposition circles it (tangent to the course: flown at the bank it needs)
        instead of ``target_xy``."""
        t_call = time.monotonic()
        reflex = asyncio.create_task(self._command(row, target_xy, alt_rel_m, t_reading, circle), name="reflex")
        name = self._message
        await asyncio.sleep(0)  # the reflex task sends its command in its first step
        while not reflex.done() and (self.vehicle.sent_monotonic(name) or 0.0) < t_call \
                and time.monotonic() - t_call < REFLEX_WIRE_WAIT_S:
            await asyncio.sleep(0.0002)
        then()
        return reflex

    async def _command(self, row: Row, target_xy: np.ndarray, alt_rel_m: float, t_reading: float,
                       circle: TurnFirst | None = None) -> None:
        t_call = time.monotonic()
        name = self._message
        try:
            if name == "RC_CHANNELS_OVERRIDE":
                s = row.surfaces
                started = asyncio.Event()
                throttle = throttle_after_change(s.throttle_pct, self.vehicle.state.throttle_pct)
                cmd = SurfaceCommand(s.aileron_deg, s.elevator_deg, s.rudder_deg, throttle)
                hold = asyncio.get_running_loop().create_task(self._hold(cmd, started))
                self._holds.add(hold)  # outlives the reroute flow: held for REFLEX_S, then released
                hold.add_done_callback(self._holds.discard)
                await asyncio.wait_for(started.wait(), REFLEX_S)
                return
            if circle is None:
                await self.goto(target_xy, alt_rel_m)
            else:
                await self._reposition(np.asarray(circle.center_xy), alt_rel_m, circle.radius_m, not circle.clockwise)
        finally:
            sent = self.vehicle.sent_monotonic(name)
            if sent is not None and sent >= t_call:
                self.latencies.append(sent - t_reading)

    async def goto(self, target_xy: np.ndarray, alt_rel_m: float) -> None:
        """GUIDED to ``target_xy``, circling it at the tightest turn."""
        radius, ccw = self._circle(target_xy)
        await self._reposition(np.asarray(target_xy, dtype=float), alt_rel_m, radius, ccw)

    async def _reposition(self, xy: np.ndarray, alt_rel_m: float, radius_m: float | None, ccw: bool) -> None:
        lat, lon, _ = self.vehicle.frame.to_geodetic(np.asarray(xy, dtype=float))
        self.mission.guided()
        await self.vehicle.reposition(float(lat), float(lon), float(alt_rel_m), loiter_radius_m=radius_m, ccw=ccw)

    def _circle(self, target_xy: np.ndarray) -> tuple[float | None, bool]:
        """The loiter circle of a reposition: the tightest turn at the airspeed flown, counter-clockwise when
        the point lies left of the course (None, False: WP_LOITER_RAD when the state is not known)."""
        s = self.vehicle.state
        if not all(math.isfinite(v) for v in (s.e_m, s.n_m, s.course_deg, s.airspeed_m_s)):
            return None, False
        left = side_of((s.e_m, s.n_m), s.course_deg, target_xy) == "left"
        return round(self.vehicle.aircraft.turn_radius_m(max(s.airspeed_m_s, 1.0)), 1), left

    async def _hold(self, cmd: SurfaceCommand, started: asyncio.Event) -> None:
        async with self.vehicle.surface_override(cmd, REFLEX_S):
            started.set()
            await asyncio.sleep(REFLEX_S)

    async def release(self) -> None:
        """Hand every held surface back (each override releases its channels on the way out)."""
        for hold in list(self._holds):
            hold.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await hold
