"""Obstacle layouts beyond the shipped scenarios (config/scenarios/layouts/): what must hold on every one."""

from __future__ import annotations

from pathguard.testing import SimHarness


async def test_a_climb_that_cuts_off_a_reroute_upload_still_ends_at_home(tmp_path):
    """A mast 35 m short of TP1: leaving TP1 the aircraft meets it again, turns, and climbs mid-reroute.
    The climb ends on a verified mission (the one on board, or the plan in force uploaded again), not
    circling in GUIDED: every TP is visited and the aircraft comes home, with no error on the way."""
    async with SimHarness("layouts/mast_near_tp", speedup=25, out_dir=tmp_path) as h:
        assert await h.finished(timeout=120)
        summary = h.summary()
    assert summary["home_reached"] and summary["tps_planned"] == len(summary["tps_visited"]), summary
    assert not h.of_kind("error"), h.of_kind("error")[:3]
    assert h.of_kind("decision") and h.of_kind("reroute")
