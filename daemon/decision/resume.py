"""A flight carried on across a restart: what was persisted, and the mission found on board.

The daemon persists the plan in force (and one being uploaded), the visited TPs, the epoch, the
obstacle map and the failsafe state. On a restart in flight the mission read from the autopilot is
matched against those plans; with no usable state it is read back into legs (waypoints over a TP
are that TP, over Home are Home passes, the rest detours) and every TP before MISSION_CURRENT
counts as visited.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pathguard.decision.active_route import Leg, RoutePlan
from pathguard.link.missions import MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT

STATE_VERSION = 2
MATCH_M = 5.0  # a waypoint this close to a TP (or Home) is that TP (or a Home pass)
HOME_SHIFT_M = 2.0  # Home moved by less between two runs: the same flight


def mission_identity(tps_xy: np.ndarray, labels: Sequence[str]) -> dict[str, Any]:
    """Names the mission in the state: its TPs in the Home frame, and their labels."""
    return {"labels": list(labels), "tps": [[round(float(x), 2), round(float(y), 2)] for x, y in np.asarray(tps_xy)]}


def same_mission(persisted: Any, tps_xy: np.ndarray, labels: Sequence[str]) -> bool:
    """Was the state persisted for this mission round this Home? ArduPlane moves Home to where the
    EKF puts the aircraft when it arms, a few centimetres off the Home a first run framed the TPs
    in, so a restart in the same flight sees them shifted by as much: within HOME_SHIFT_M they are
    the same; another mission, or another field, is not."""
    if not isinstance(persisted, dict) or persisted.get("labels") != list(labels):
        return False
    try:
        tps = np.asarray(persisted.get("tps"), dtype=float)
    except (TypeError, ValueError):
        return False
    here = np.asarray(tps_xy, dtype=float)
    return tps.shape == here.shape and (tps.size == 0 or float(np.max(np.abs(tps - here))) <= HOME_SHIFT_M)


def plan_to_state(plan: RoutePlan | None) -> dict[str, Any] | None:
    if plan is None:
        return None
    return {"epoch": plan.epoch, "source": plan.source,
            # Full precision: a leg rounded to the millimetre can come back a unit of 1e-7 degrees off, and a
            # restart then no longer knows the mission on board for its own (a detour point's, say).
            "legs": [[leg.role, float(leg.xy[0]), float(leg.xy[1]), leg.tp, leg.alt_m,
                      *([] if leg.accept_m is None else [leg.accept_m])] for leg in plan.legs]}


def plan_from_state(d: dict[str, Any] | None) -> RoutePlan | None:
    if not d:
        return None
    legs = tuple(Leg(role, (float(x), float(y)), None if tp is None else int(tp), None if alt is None else float(alt),
                     float(accept[0]) if accept and accept[0] is not None else None)
                 for role, x, y, tp, alt, *accept in d["legs"])
    return RoutePlan(int(d["epoch"]), str(d["source"]), legs)


def plan_from_items(items: Sequence[Any], frame: Any, tps_xy: np.ndarray, cruise_alt_m: float,
                    epoch: int) -> RoutePlan:
    """The legs of a mission read from the autopilot (item 0 is Home and is skipped)."""
    tps = np.asarray(tps_xy, dtype=float).reshape(-1, 2)
    legs: list[Leg] = []
    for it in items[1:]:
        if it.command == MAV_CMD_NAV_TAKEOFF:
            legs.append(Leg("takeoff", (0.0, 0.0)))
        elif it.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            legs.append(Leg("return", (0.0, 0.0)))
        elif it.command == MAV_CMD_NAV_WAYPOINT:
            e, n = (float(v) for v in np.asarray(frame.en(it.x / 1e7, it.y / 1e7)).ravel()[:2])
            alt = None if abs(float(it.z) - cruise_alt_m) < 0.02 else float(it.z)
            d = np.hypot(tps[:, 0] - e, tps[:, 1] - n) if len(tps) else np.array([])
            if len(d) and float(d.min()) < MATCH_M:
                legs.append(Leg("tp", (e, n), int(d.argmin()), alt))
            elif np.hypot(e, n) < MATCH_M:
                legs.append(Leg("home", (e, n), None, alt))
            else:
                legs.append(Leg("detour", (e, n), None, alt))
        else:
            legs.append(Leg("detour", (0.0, 0.0)))  # a command we never upload: keeps the numbering
    return RoutePlan(epoch, "on_board", tuple(legs))


def visited_before(plan: RoutePlan, current_seq: int | None) -> list[int]:
    """TPs of ``plan`` before item ``current_seq`` (the aircraft flies towards ``current_seq``)."""
    if not current_seq:
        return []
    return [leg.tp for leg in plan.legs[:max(0, current_seq - 1)] if leg.role == "tp" and leg.tp is not None]
