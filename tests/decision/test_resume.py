"""The state a restart uses names its mission: the same TPs round the same Home, within Home's drift."""

from __future__ import annotations

import json

import numpy as np

from pathguard.decision.resume import HOME_SHIFT_M, mission_identity, same_mission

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
