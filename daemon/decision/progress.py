"""The tour's progress: which TPs were passed, and whether the tour closed at Home.

A TP counts as passed on MISSION_ITEM_REACHED for its item, or when MISSION_CURRENT moves past
it within the same mission (MISSION_ITEM_REACHED is sent once and lost if the link is down).
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

from pathguard.decision.active_route import Leg, RoutePlan
from pathguard.link.state import PlaneMode, VehicleState

HOME_REACHED_M = 90.0  # RTL loiters round Home; inside this the tour is closed


class TourProgress:
    """TPs passed (``visited``, in the order passed) and the tour's end (``completed``)."""

    def __init__(self, labels: list[str], events: Any) -> None:
        self.labels = labels
        self.events = events
        self.visited: list[int] = []
        self.home_reached = False
        self.completed = asyncio.Event()
        self._reached_count = 0  # MISSION_ITEM_REACHED messages seen: the same seq twice is two events
        self._current: tuple[int, int] | None = None  # (id of the plan in force, mission_current) last seen

    @property
    def remaining(self) -> list[int]:
        seen = set(self.visited)
        return [i for i in range(len(self.labels)) if i not in seen]

    def on_item_reached(self, s: VehicleState, plan: RoutePlan | None) -> Leg | None:
        """A new MISSION_ITEM_REACHED in ``s``: its TP passed; the temporary TP it was, if one."""
        reached = None
        count = s.items_reached
        if count != self._reached_count and s.last_item_reached is not None and plan is not None:
            self._reached_count = count
            leg = plan.role_of(s.last_item_reached)
            if leg is not None and leg.role == "tp":
                self._pass(leg.tp, s.last_item_reached)
            if leg is not None and leg.role == "temp":
                self.events.emit("temporary_tp_reached", seq=s.last_item_reached)
                reached = leg
        return reached

    def check_home(self, s: VehicleState) -> None:
        """Every TP passed and back within HOME_REACHED_M of Home: the tour is closed."""
        if not self.remaining and s.home is not None and math.isfinite(s.e_m) and not self.home_reached \
                and math.hypot(s.e_m, s.n_m) < HOME_REACHED_M:
            self.home_reached = True
            self.events.emit("home_reached", tps_visited=len(self.visited))
            self.completed.set()

    def infer(self, s: VehicleState, plan: RoutePlan | None) -> None:
        """TPs MISSION_CURRENT moved past within the same mission, in AUTO or the mission's RTL."""
        if s.custom_mode not in (PlaneMode.AUTO, PlaneMode.RTL):
            return
        cur = s.mission_current
        if cur is None or plan is None:
            return
        before = self._current
        self._current = (id(plan), cur)
        if before is None or before[0] != id(plan) or cur <= before[1]:
            return
        for seq in range(max(1, before[1]), cur):
            leg = plan.role_of(seq)
            if leg is not None and leg.role == "tp":
                self._pass(leg.tp, seq, inferred=True)

    def _pass(self, tp: int, seq: int, **how: Any) -> None:
        if tp in self.visited:
            return
        self.visited.append(tp)
        self.events.emit("tp_reached", tp=self.labels[tp], seq=seq, remaining=len(self.remaining), **how)
