"""The state a restart uses names its mission: the same TPs round the same Home, within Home's drift."""

from __future__ import annotations

import json

import numpy as np

from pathguard.decision.active_route import Leg, RoutePlan
from pathguard.decision.resume import HOME_SHIFT_M, mission_identity, plan_from_state, plan_to_state, same_mission

TPS = np.array([[120.04, -35.06], [400.0, 210.55], [-80.949, 300.0]])
LABELS = ["1", "2", "3"]


def persisted() -> object:
    return json.loads(json.dumps(mission_identity(TPS, LABELS)))  # as read back from the file


def test_home_moved_by_centimetres_is_the_same_flight():
    # ArduPlane re-sets Home where the EKF puts the aircraft at arming: a few cm, across rounding steps.
    for shift in ([0.03, -0.02], [-0.6, 0.4], [HOME_SHIFT_M - 0.01, 0.0]):
        assert same_mission(persisted(), TPS + np.array(shift), LABELS), shift


def test_another_home_or_mission_is_not_used():
    assert not same_mission(persisted(), TPS + np.array([HOME_SHIFT_M + 0.5, 0.0]), LABELS)
    assert not same_mission(persisted(), TPS, ["1", "2", "4"])
    assert not same_mission(persisted(), TPS[:2], LABELS[:2])
    assert not same_mission(persisted(), np.vstack([TPS, [[5.0, 5.0]]]), [*LABELS, "4"])


def test_a_malformed_or_old_identity_is_not_used():
    for bad in (None, "3f2a9c0d1e2b4a5c", {"labels": LABELS}, {"labels": LABELS, "tps": "x"},
                {"labels": LABELS, "tps": [[1.0, 2.0, 3.0]]}, {"labels": LABELS, "tps": [[1.0, None]] * 3}):
        assert not same_mission(bad, TPS, LABELS), bad


def test_a_persisted_plan_comes_back_as_it_was_uploaded():
    """A restart knows the mission on board for its own by rebuilding the items from the persisted plan:
    every leg must come back exactly, or a point computed in flight (the turn point after the takeoff,
    a detour) lands a unit of 1e-7 degrees off when converted again, and the flight is not adopted."""
    from pathguard.configuration import MissionConfig
    from pathguard.geodesy import LocalFrame
    from pathguard.link.missions import build_mission_items, compare_missions

    rng = np.random.default_rng(5)
    legs = tuple(Leg(role, (float(x), float(y)), tp) for (x, y), role, tp in zip(
        rng.uniform(-400.0, 400.0, (40, 2)), ["detour", "temp", "tp"] * 14, [None, None, 0] * 14, strict=False))
    legs = (*legs, Leg("tp", (12.5, -7.25), 1, None, 30.0))  # a TP at the flight search's own radius
    plan = RoutePlan(3, "nn", legs)
    back = plan_from_state(json.loads(json.dumps(plan_to_state(plan))))
    assert back == plan
    # a state written before legs had their own radius still loads, at the mission's
    old = plan_to_state(RoutePlan(3, "nn", legs[:-1]))
    assert all(len(leg) == 5 for leg in old["legs"]) and plan_from_state(old) == RoutePlan(3, "nn", legs[:-1])
    frame = LocalFrame(-35.363261, 149.165230, 584.0)
    def items(plan_legs):
        return build_mission_items([leg.xy for leg in plan_legs], MissionConfig(), frame=frame,
                                   accept_m=[leg.accept_m for leg in plan_legs])

    assert not compare_missions(items(legs), items(back.legs))
