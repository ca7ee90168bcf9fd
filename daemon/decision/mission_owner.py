"""The one owner of the mission on board: it alone uploads, verifies, sets the current item,
changes the mode on a mission's behalf, and holds the epoch every plan is judged by.

A plan becomes the plan in force only once the autopilot holds it verified; a plan of an older
epoch than the newest situation is never made to fly; an upload that fails while the link had to
park the aircraft in LOITER is kept as pending, retried by the decision task's tick, and AUTO is
resumed at the item that was being flown. Which item that is survives a change of numbering (a
takeoff item more or less) through ``seq_in``. A mission the link finds changed on board after a
link loss or an autopilot reboot (``Vehicle.recoveries``) is mended here: the plan in force again.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

from pathguard.configuration import Config
from pathguard.decision.active_route import Leg, RoutePlan
from pathguard.link.missions import build_mission_items, takeoff_turn_point, with_home_passes
from pathguard.link.state import PlaneMode
from pathguard.report.events import EventLog

RESTORE_RETRY_S = 1.0  # wall seconds between uploads of the plan in force over a changed mission


class MissionOwner:
    def __init__(self, cfg: Config, vehicle: Any, events: EventLog) -> None:
        self.cfg = cfg
        self.vehicle = vehicle
        self.events = events
        self.epoch = 0  # bumped by every situation change; a plan of an older epoch never flies
        self.plan: RoutePlan | None = None  # verified on board
        self.uploading: RoutePlan | None = None  # the plan whose upload began last
        # A plan still to upload: (plan, the item to resume AUTO at, or None: its head flies already).
        self.pending: tuple[RoutePlan, int | None] | None = None
        self.pending_try_t = 0.0
        self.uploads: dict[str, int] = {}  # upload outcomes, counted
        self.upload_retries = 0
        self._recoveries_seen = 0  # the link's re-verifications already looked at
        self._restore_due: str | None = None  # the cause of a change on board still to mend
        self._restore_try_t = -RESTORE_RETRY_S
        self._activating = 0  # uploads under way (a restore must not supersede a newer plan's)
        self.commanded_mode: int | None = None  # the last mode pathguard put the aircraft in
        self.auto_seq: int | None = None  # the last mission item seen current in AUTO

    # ------------------------------------------------------------------ layout
    def items(self, legs: list[Leg], *, takeoff: bool) -> list[Any]:
        """The mission items for ``legs`` (takeoff first when asked, the return last)."""
        mission_cfg = replace(self.cfg.mission, takeoff=takeoff)
        flown = [leg for leg in legs if leg.role in ("home", "tp", "temp", "detour")]
        route = [(leg.xy[0], leg.xy[1], leg.alt_m if leg.alt_m is not None else self.cfg.mission.cruise_alt_m)
                 for leg in flown]
        return build_mission_items(route, mission_cfg, self.vehicle.frame, accept_m=[leg.accept_m for leg in flown])

    def framed(self, legs: list[Leg], *, takeoff: bool, home_alt_m: float | None = None,
               takeoff_heading_deg: float = math.nan) -> list[Leg]:
        """The legs as they map onto mission seq 1..N: a takeoff first (then over Home, when the tour is
        to start there: NAV_TAKEOFF ends some way out along the takeoff heading; the turn back is decided by a
        point on one side when that heading is known), the return last (a waypoint over Home, at
        ``home_alt_m`` or cruise, then NAV_RETURN_TO_LAUNCH)."""
        head = [Leg("takeoff", (0.0, 0.0))] if takeoff else []
        tour = with_home_passes(legs, Leg("home", (0.0, 0.0), None, home_alt_m), self.cfg.mission, takeoff=takeoff)
        if head and tour and tour[0].role == "home" and legs and math.isfinite(takeoff_heading_deg):
            a = self.vehicle.aircraft
            radius = a.turn_radius_m(max(a.airspeed_cruise_m_s, a.airspeed_max_m_s))
            turn = takeoff_turn_point(takeoff_heading_deg, legs[0].xy, self.cfg.mission.takeoff_alt_m, radius)
            head.append(Leg("detour", turn))
        return [*head, *tour, Leg("return", (0.0, 0.0))]

    @staticmethod
    def seq_in(new: RoutePlan, old: RoutePlan, seq: int) -> int:
        """Item ``seq`` of ``old`` as numbered in ``new`` (the same legs, a takeoff item more or less)."""
        def offset(p: RoutePlan) -> int:
            return 1 if p.legs and p.legs[0].role == "takeoff" else 0
        return max(1, min(seq - offset(old) + offset(new), len(new.legs)))

    # ------------------------------------------------------------------ the mission on board
    async def activate(self, plan: RoutePlan, *, takeoff: bool = False) -> bool:
        """Upload and verify ``plan``; it becomes the plan in force only once verified."""
        self._activating += 1
        try:
            return await self._activate(plan, takeoff)
        finally:
            self._activating -= 1

    async def _activate(self, plan: RoutePlan, takeoff: bool) -> bool:
        items = self.items(list(plan.legs), takeoff=takeoff)
        self.uploading = plan  # persisted: a restart during the upload recognises this mission on board
        for attempt in (1, 2):
            result = await self.vehicle.upload_mission(items)
            self.uploads[result.outcome] = self.uploads.get(result.outcome, 0) + 1
            self.events.emit("upload", source=plan.source, epoch=plan.epoch, items=len(items),
                             verified=result.verified, outcome=result.outcome, upload_ms=round(result.upload_ms, 1),
                             verify_ms=round(result.verify_ms, 1), attempt=attempt,
                             restored_last_verified=result.restored_last_verified)
            if result.verified:
                self.plan = plan
                return True
            if result.outcome in ("superseded", "closed") or plan.epoch != self.epoch:
                return False
            self.upload_retries += 1  # a NACK or a timeout may be passing: once more before giving up
        if self.link_loitered():
            # The link parked the aircraft in LOITER (AUTO would have flown an unverified mission): the
            # tick uploads the newest such plan again and resumes AUTO at the item it was flying. A whole
            # route still to follow the head that flew (pending with no item) is that plan: extending it
            # alone, keeping the item current, would leave the aircraft circling in LOITER.
            if self.pending is not None and self.pending[1] is None:
                plan = self.pending[0]
            seq = self.seq_in(plan, self.plan, self.auto_seq or 1) if self.plan is not None else 1
            self.pending, self.pending_try_t = (plan, seq), time.monotonic()
            self.events.emit("upload_failed_loiter", source=plan.source, epoch=plan.epoch, resume_seq=seq)
        return False

    async def restore_changed(self) -> bool:
        """The link re-verified the mission on board after a link loss or a reboot and found it changed
        (or could not read it): the plan in force uploaded again (every RESTORE_RETRY_S until it
        verifies), unless a newer plan is on its way up or has put a verified mission there meanwhile.
        True when it went back verified now."""
        recoveries = getattr(self.vehicle, "recoveries", ())
        for r in recoveries[self._recoveries_seen:]:
            if r.get("outcome") in ("changed", "download_failed"):
                self._restore_due = r.get("cause", "link")
        self._recoveries_seen = len(recoveries)
        if self._restore_due is None or self._activating or self.pending:
            return False  # nothing to mend, or a newer plan is on its way up: looked at again next tick
        if self.vehicle.mission_on_vehicle_verified or self.plan is None:
            self._restore_due = None  # put right meanwhile
            return False
        if time.monotonic() - self._restore_try_t < RESTORE_RETRY_S:
            return False
        self._restore_try_t = time.monotonic()
        ok = await self.activate(replace(self.plan, epoch=self.epoch))
        self.events.emit("mission_restored", cause=self._restore_due, verified=ok, source=self.plan.source,
                         epoch=self.epoch)
        if ok:
            self._restore_due = None
        return ok

    def link_loitered(self) -> bool:
        """Is the aircraft in (or going to) the LOITER the link chose after a failed upload?"""
        return self.vehicle.commanded_mode == PlaneMode.LOITER != self.commanded_mode

    async def keep_place(self, old: RoutePlan, new: RoutePlan) -> None:
        """After ``new`` replaced ``old`` on board: the item flown now, read after the upload (the
        aircraft flew on during it; ArduPlane keeps the current index through an upload), stays current."""
        current = self.vehicle.state.mission_current or 1
        await self.vehicle.set_current_item(self.seq_in(new, old, current))

    def at_altitude(self, plan: RoutePlan, alt_m: float, source: str) -> RoutePlan:
        """``plan``'s route (from its first leg after any takeoff) with every waypoint at ``alt_m``: the
        same legs, the pass over Home and the return framed once, at that altitude too."""
        tail = len(self.framed([], takeoff=False)) - 1  # what framing adds after the route
        legs = [replace(leg, alt_m=alt_m) for leg in plan.legs[:len(plan.legs) - 1 - tail]
                if leg.role in ("home", "tp", "temp", "detour")]
        return RoutePlan(plan.epoch, source, tuple(self.framed(legs, takeoff=False, home_alt_m=alt_m)))

    async def fly_at(self, alt_m: float, source: str) -> bool:
        """The plan in force again at ``alt_m`` (a LIDAR failsafe raises it, its end lowers it), the
        item being flown kept current."""
        old = self.plan
        if old is None:
            return False
        new = self.at_altitude(old, alt_m, source)
        if not await self.activate(new):
            return False
        await self.keep_place(old, new)
        return True

    async def start(self, first_item: int = 1) -> None:
        """Fly the verified mission from the ground: current item, arm, AUTO."""
        self.commanded_mode = PlaneMode.AUTO
        await self.vehicle.start_mission(first_item)

    async def resume_auto(self, seq: int) -> None:
        """AUTO at item ``seq`` of the plan in force."""
        self.commanded_mode = PlaneMode.AUTO
        await self.vehicle.resume_auto(seq)

    async def resume_auto_verified(self, seq: int) -> bool:
        """AUTO at ``seq`` on a verified mission: the one on board, or, when an upload cut off has left it
        half-written, the plan in force uploaded again (under the current epoch). False: no verified one."""
        if not self.vehicle.mission_on_vehicle_verified:
            if self.plan is None or not await self.activate(replace(self.plan, epoch=self.epoch)):
                return False
            self.events.emit("route_restored", source=self.plan.source, epoch=self.epoch, resume_seq=seq)
        await self.resume_auto(seq)
        return True

    async def set_mode(self, mode: int) -> None:
        self.commanded_mode = mode
        await self.vehicle.set_mode(mode)

    def guided(self) -> None:
        """A reposition is about to put the aircraft in GUIDED: pathguard's own mode change."""
        self.commanded_mode = PlaneMode.GUIDED

    def summary(self) -> dict[str, Any]:
        return {"uploads": dict(self.uploads), "upload_retries": self.upload_retries}
