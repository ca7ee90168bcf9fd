"""Every shipped scenario flown end to end: simulator, real MAVSDK, daemon, worker process."""

from __future__ import annotations

import gc
import json

import pytest

from pathguard.testing import SimHarness

SPEEDUP = 25.0


async def fly(name: str, tmp_path) -> tuple[dict, SimHarness]:
    async with SimHarness(name, speedup=SPEEDUP, out_dir=tmp_path) as h:
        assert await h.finished(timeout=120)
        summary = h.write_report()
    return summary, h


def flown_ok(summary: dict) -> None:
    assert summary["completed"]
    assert 0 == summary["collisions"]
    assert summary["home_reached"]
    assert summary["tps_planned"] == len(summary["tps_visited"])


async def test_figure6_diverts_to_tp11_and_flies_the_loop_reversed(tmp_path):
    """Figure 6: the obstacle on leg Home->1 makes NN divert to TP 11; the route continues 10..1 and Home."""
    summary, h = await fly("figure6", tmp_path)
    flown_ok(summary)
    assert [f"TP{i}" for i in range(11, 0, -1)] == summary["tps_visited"]
    reroute = h.of_kind("reroute")[0]
    assert ("TP11", True) == (reroute["next_tp"], reroute["hard_turn"])  # nothing else near: the hard turn flies
    decision = h.of_kind("decision")[0]
    assert (6, "00001", True) == (decision["case"], decision["bits"], decision["nn_side"])
    assert summary["replans"] >= 1
    assert h.of_kind("sga_active")
    # One obstacle, one reroute: the replanned loop, flown to its end, brings the aircraft into TP1 (beside the
    # tower) so that the turn after it points away, not across the tower inside the head's block distance.
    assert 1 == summary["reroutes"], h.of_kind("decision")
    # The NN reroute flies first as a short mission (detour, TP11, Home): a few items, not the whole tour.
    nn = h.of_kind("nn_active")[0]
    head_upload = next(e for e in h.of_kind("upload") if e["source"] == "nn")
    assert nn["items"] == head_upload["items"] <= 8
    for name in ("route.png", "events.jsonl", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert summary == json.loads((tmp_path / "summary.json").read_text())
    # The ground station was told, in order, as it happened (sent by the companion, 1/195).
    told = [s.text for s in h.sim.statustexts if (s.sysid, s.compid) == (1, 195) and s.text.startswith("pathguard:")]
    expected = ["pathguard: mission started", "pathguard: reroute left to TP11", "pathguard: replanned route active",
                "pathguard: home, 11 TPs visited"]
    assert expected == [t for t in told if t in expected]
    assert any(t.startswith("pathguard: obstacle head") for t in told)


async def test_no_obstacle_flies_the_planned_route_unchanged(tmp_path):
    """Without obstacles there is no reroute, and the TPs are flown in the planned order. What
    start-up made is frozen out of the garbage collector before the flight (no full-collection stall)."""
    gc.unfreeze()
    assert 0 == gc.get_freeze_count()
    summary, h = await fly("no_obstacle", tmp_path)
    assert gc.get_freeze_count() > 10_000
    flown_ok(summary)
    assert (0, 0) == (summary["reroutes"], summary["replans"])
    assert h.of_kind("plan")[0]["order"] == summary["tps_visited"]
    assert 1 == len(h.of_kind("upload"))
    # What the planner predicts the aircraft flies, TP1 to TP3 (two 90-degree corners), is what it flew.
    predicted = summary["predicted"]
    assert 10.0 == predicted["airspeed_m_s"]
    assert abs(predicted["difference_pct"]) <= 5.0
    assert predicted["first_to_last_tp_m"] > 500.0
    # At 10 m/s every TP is overflown, inside the acceptance radius, as the prediction says it is.
    assert 0 == summary["tps_outside_acceptance"] == predicted["tps_passed"]
    assert summary["tp_closest_m"]["max"] <= 15.0
    assert 0 == h.of_kind("plan")[0]["flown_moves"]  # a tour flown as drawn has nothing to improve


@pytest.mark.parametrize(("name", "bits", "decision"), [("left_turn", "01001", "left"),
                                                       ("right_turn", "10001", "right")])
async def test_one_side_blocked_turns_to_the_other(tmp_path, name, bits, decision):
    """With one side blocked Table 1 turns to the clear side, and the reroute goes that way: by a GUIDED
    reposition to the temporary TP, not the hard turn's circle, which a stopped daemon would leave the aircraft
    flying round into the wall its side beam sees (``reroute`` ``hard_turn``)."""
    summary, h = await fly(name, tmp_path)
    flown_ok(summary)
    first = h.of_kind("decision")[0]
    assert (bits, decision) == (first["bits"], first["decision"])
    reroute = h.of_kind("reroute")[0]
    assert (decision, False) == (reroute["side"], reroute["hard_turn"])


async def test_climb_over_a_wide_low_obstacle(tmp_path):
    """Both sides blocked and up clear: climb over it, stay on the route, then resume AUTO."""
    summary, h = await fly("climb", tmp_path)
    flown_ok(summary)
    assert "climb" == h.of_kind("decision")[0]["decision"]
    assert h.of_kind("climb")
    assert "climb" == h.of_kind("manoeuvre_done")[0]["manoeuvre"]
    assert not h.of_kind("reroute")


async def test_two_obstacles_each_rerouted(tmp_path):
    """Two obstacles in sequence are each sensed and avoided, under a newer epoch each time."""
    summary, h = await fly("two_obstacles", tmp_path)
    flown_ok(summary)
    assert 2 <= len(h.of_kind("obstacle"))
    epochs = [e["epoch"] for e in h.of_kind("decision")]
    assert epochs == sorted(set(epochs))


async def test_obstacle_on_the_last_leg(tmp_path):
    """An obstacle on the leg back Home is avoided with no TPs left, and the tour still closes at Home."""
    summary, h = await fly("last_leg", tmp_path)
    flown_ok(summary)
    assert 1 <= summary["reroutes"]
    reroute = h.of_kind("reroute")[0]
    assert reroute["next_tp"] is None
