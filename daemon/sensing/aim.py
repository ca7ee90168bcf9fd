"""The pointer aimed along the ground track: head looks where the aircraft goes, not where its nose points.

In a crosswind a wing flies crabbed, its nose asin(crosswind / airspeed) into the wind: 20-30
degrees at 3.5-5 m/s on a 10 m/s aircraft, two to three times the head window. A head beam on
the nose then passes beside an obstacle on the track until the aircraft is close
(``config/scenarios/layouts/crosswind_tower.toml``: seen at 17 m on the nose). The crab is the
ground velocity's course less the heading, both in telemetry (GLOBAL_POSITION_INT's velocity,
ATTITUDE's yaw); the pointer turns its whole pattern by it, held to its travel.
"""

from __future__ import annotations

import math
from typing import Any

from pathguard.logs import get_logger

log = get_logger("sensing.aim")

MIN_GROUNDSPEED_M_S = 3.0  # slower (on the ground, a wing in a gale) the course says nothing of the crab
AIM_STEP_DEG = 2.0  # an aim change smaller than this is not logged


def crab_deg(s: Any) -> float:
    """The ground track's angle off the nose, clockwise (positive: the aircraft drifts to the right); 0 when unknown."""
    if not (math.isfinite(s.course_deg) and math.isfinite(s.heading_deg)) or not (
            s.groundspeed_m_s >= MIN_GROUNDSPEED_M_S):
        return 0.0
    return (s.course_deg - s.heading_deg + 180.0) % 360.0 - 180.0


class TrackAim:
    """Keeps ``schedule`` (a ``PointingSchedule``) aimed along the track of the vehicle whose states
    (``VehicleState``: course, heading, groundspeed) it is fed."""

    def __init__(self, schedule: Any) -> None:
        self.schedule = schedule
        self._told = 0.0

    def on_state(self, s: Any) -> float:
        aim = self.schedule.aim(crab_deg(s))
        if abs(aim - self._told) >= AIM_STEP_DEG:
            self._told = aim
            log.debug("lidar_aim", aim_deg=round(aim, 1))
        return aim

    async def run(self, vehicle: Any) -> None:
        """Follow the vehicle's snapshots until cancelled."""
        async for s in vehicle.states():
            self.on_state(s)
