"""Faults injected into whole flights: the simulator, real MAVSDK, the daemon and its worker process."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from pathlib import Path

import pytest

from pathguard.bench.faults import newest_epoch_flies
from pathguard.configuration import load_config
from pathguard.link.missions import compare_missions
from pathguard.service.sim_flight import SLOWEST_SPEEDUP
from pathguard.testing import SimHarness, fly_honestly

FAULTS = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "faults"
SPEEDUP = 25.0


def scenario(name: str) -> Path:
    return FAULTS / f"{name}.toml"


async def fly(name: str | Path, tmp_path: Path, config=None, *, honest: bool = False) -> tuple[dict, SimHarness]:
    """One flight at SPEEDUP; ``honest``: flown again slower while its loop fell behind the simulated clock,
    for a fault whose course depends on wall time (the worker's timeouts) against simulated time."""
    def keep(h: SimHarness) -> None:
        h.mission_on_sim = list(h.sim.mission_items())
        h.last_verified = h.daemon.vehicle.last_verified_mission

    return await fly_honestly(name if isinstance(name, Path) else scenario(name), tmp_path, speedup=SPEEDUP,
                              timeout_s=90, config=config, slowest=SLOWEST_SPEEDUP if honest else SPEEDUP, keep=keep)


def flown_ok(summary: dict) -> None:
    assert summary["completed"]
    assert 0 == summary["collisions"]
    assert summary["tps_planned"] == len(summary["tps_visited"])
    assert len(set(summary["tps_visited"])) == len(summary["tps_visited"])


def kinds(h: SimHarness) -> list[str]:
    return [e["kind"] for e in h.events]


def after(h: SimHarness, first: str) -> list[dict]:
    """The events from the first ``first`` on."""
    k = kinds(h)
    return h.events[k.index(first):] if first in k else []


def same_mission_on_board(h: SimHarness) -> None:
    """The autopilot holds exactly the last verified mission: nothing partial, nothing doubled."""
    assert h.last_verified is not None
    assert [] == compare_missions(h.last_verified, h.mission_on_sim)


def auto_only_on_verified(h: SimHarness) -> None:
    """Every switch to AUTO comes after a verified upload and no failed upload since."""
    verified = True
    for e in h.events:
        if e["kind"] == "upload":
            verified = e["verified"] or e.get("restored_last_verified", False)
        if e["kind"] == "mode" and e["mode"] == "AUTO":
            assert verified, e


# ---------------------------------------------------------------------------- link


async def test_link_drop_in_cruise_reconnects_and_reverifies(tmp_path):
    """A silent link in cruise is detected, the mission is re-verified on reconnect and the flight completes."""
    summary, h = await fly("link_drop_cruise", tmp_path)
    flown_ok(summary)
    assert ["link_lost", "link_restored", "mission_reverified"] == [
        k for k in kinds(h) if k in ("link_lost", "link_restored", "mission_reverified")]
    assert "verified" == h.of_kind("mission_reverified")[0]["outcome"]
    assert 1 == len(h.of_kind("upload"))
    same_mission_on_board(h)


async def test_link_drop_during_an_upload_leaves_no_partial_mission(tmp_path):
    """A link drop as the reroute is uploaded: the upload completes verified after reconnect, nothing partial."""
    summary, h = await fly("link_drop_upload", tmp_path)
    flown_ok(summary)
    assert h.of_kind("link_lost") and h.of_kind("link_restored")
    nn = [e for e in h.of_kind("upload") if e["source"] == "nn"]
    assert nn and nn[-1]["verified"]
    assert h.of_kind("nn_active") or h.of_kind("sga_active")
    auto_only_on_verified(h)
    same_mission_on_board(h)


async def test_autopilot_reboot_is_detected_and_the_mission_restored(tmp_path):
    """An autopilot restart in flight is detected, the mission re-uploaded and verified, and AUTO resumed."""
    summary, h = await fly("autopilot_reboot", tmp_path)
    flown_ok(summary)
    assert 1 == summary["link"]["reboots"]
    assert "changed" == h.of_kind("mission_reverified")[0]["outcome"]  # found by the link ...
    restored = h.of_kind("mission_restored")  # ... mended by the mission owner: the plan in force again
    assert restored and restored[-1]["verified"] and "reboot" == restored[-1]["cause"]
    assert "autopilot rebooted" == h.of_kind("resume")[0]["reason"]
    assert not h.of_kind("stand_down")
    same_mission_on_board(h)


# ---------------------------------------------------------------------------- LIDAR


@pytest.mark.parametrize(("name", "action", "mode"), [("lidar_stale", "continue_raised", None),
                                                      ("lidar_disconnect", "loiter", "LOITER"),
                                                      ("lidar_stale", "rtl", "RTL")])
async def test_lidar_outage_takes_the_configured_failsafe_and_recovers(tmp_path, name, action, mode):
    """No LIDAR readings: the configured failsafe, a STATUSTEXT to the autopilot, and recovery when they return."""
    cfg = load_config()
    cfg = replace(cfg, avoidance=replace(cfg.avoidance, lidar_failsafe=action))
    summary, h = await fly(name, tmp_path, cfg, honest=True)  # a starved rig's LIDAR flaps: flown again slower
    flown_ok(summary)
    assert [action] == [e["action"] for e in h.of_kind("failsafe")]
    assert [action] == [e["action"] for e in h.of_kind("failsafe_cleared")]
    texts = [t.text for t in h.sim.statustexts]
    assert any("LIDAR unhealthy" in t for t in texts)
    assert any("LIDAR healthy again" in t for t in texts)
    modes = [e["mode"] for e in after(h, "failsafe") if e["kind"] == "mode"]
    if mode is None:
        assert {"failsafe", "failsafe_cleared"} <= {e["source"] for e in h.of_kind("upload")}
    else:
        assert mode == modes[0]
        assert "AUTO" in modes
    assert not h.of_kind("stand_down")
    assert 1 == summary["failsafes"]


async def test_lidar_garbage_is_counted_and_never_reroutes(tmp_path):
    """Corrupt LIDAR frames are counted in the summary and never cause a reroute."""
    summary, h = await fly("lidar_garbage", tmp_path)
    flown_ok(summary)
    assert (0, 0) == (summary["reroutes"], summary["replans"])
    assert summary["lidar"]["errors"]["checksum"] > 1000
    assert not h.of_kind("obstacle")


async def test_lidar_spikes_do_not_beat_the_debounce(tmp_path):
    """Single false short readings are absorbed by the debounce: no obstacle, no reroute."""
    summary, h = await fly("lidar_spike", tmp_path)
    flown_ok(summary)
    assert 3 == len(h.of_kind("fault_injected"))
    assert [] == h.flight.lidar._spikes  # every false reading was delivered
    assert (0, 0) == (summary["reroutes"], len(h.of_kind("obstacle")))


# ---------------------------------------------------------------------------- planner worker


@pytest.mark.timeout(600)
@pytest.mark.parametrize("name", ["worker_kill", "worker_hang"])
async def test_worker_failure_keeps_the_nn_route_and_the_next_replan_succeeds(tmp_path, name):
    """A killed or hung SGA worker leaves the NN route in force; it is restarted, and the same
    situation's replan, asked again of the new worker, replaces the NN detour (TPs reached meanwhile in its
    order: its route on from them; in another order: it is discarded and the NN route flies on). When a newer
    obstacle supersedes the failed replan while the worker restarts, the failure is still told and the
    newer obstacle's replan is the restarted worker's."""
    summary, h = await fly(name, tmp_path, honest=True)
    flown_ok(summary)
    failed = h.of_kind("worker_failed")
    assert [1] == [e["attempt"] for e in failed]
    assert summary["worker_restarts"] >= 1
    epoch = failed[0]["epoch"]
    k = kinds(h)
    at = h.events.index
    nn = next(e for e in h.of_kind("nn_active") if e["epoch"] == epoch)
    retried = next((e for e in h.of_kind("replan_requested") if (e["epoch"], e["attempt"]) == (epoch, 2)), None)
    if retried is None:
        # Superseded while the worker restarted: a stale situation is not asked again; the newer one is.
        cancelled = next(e for e in h.of_kind("replan_cancelled") if e["epoch"] == epoch)
        assert at(failed[0]) < at(cancelled), cancelled
        newer = next(e for e in h.of_kind("replan") if e["epoch"] > epoch and at(e) > at(cancelled))
        flies = [e for e in h.of_kind("sga_active") + h.of_kind("replan_discarded") if e["epoch"] == newer["epoch"]]
        assert flies and at(newer) < at(flies[0]), newer
        return
    stale = [e for e in h.of_kind("replan_discarded") if e["epoch"] == epoch]
    overtaken = [e for e in h.of_kind("replan_cancelled") if e["epoch"] == epoch and at(e) > at(retried)]
    outcome = min((e for e in h.of_kind("sga_active") + stale + overtaken if e["epoch"] == epoch), key=at)
    assert at(nn) < at(outcome)  # the NN route flew meanwhile
    assert at(failed[0]) < at(retried) < at(outcome)
    superseded = outcome in stale and outcome["current"] != epoch  # the retry answered after a newer obstacle
    if outcome in overtaken or superseded:
        # A newer obstacle came while the retry ran: its own replan, by the restarted worker, flies.
        assert any(at(e) > at(outcome) for e in h.of_kind("sga_active")), outcome
    else:
        assert "replan" in k[at(retried):at(outcome)]
    if outcome in stale and not superseded:
        assert "TPs reached meanwhile" == outcome["error"]
    if outcome in stale:
        assert epoch not in [e["epoch"] for e in h.of_kind("sga_active")]


# ---------------------------------------------------------------------------- uploads


async def test_rejected_upload_falls_back_then_retries(tmp_path):
    """A NACKed item: the last verified mission is put back, the upload retried and verified."""
    summary, h = await fly("upload_reject", tmp_path)
    flown_ok(summary)
    nn = [e for e in h.of_kind("upload") if e["source"] == "nn"]
    assert ["rejected", "verified"] == [e["outcome"] for e in nn]
    assert nn[0]["restored_last_verified"]
    auto_only_on_verified(h)
    same_mission_on_board(h)


async def test_upload_rejected_every_time_never_flies_auto_unverified(tmp_path):
    """Every retry NACKed: the aircraft stays on its GUIDED detour, AUTO only once a mission verifies."""
    summary, h = await fly("upload_reject_all", tmp_path)
    flown_ok(summary)
    outcomes = [e["outcome"] for e in h.of_kind("upload") if e["source"] == "nn"]
    assert ["rejected", "rejected"] == outcomes[:2]
    auto_only_on_verified(h)
    same_mission_on_board(h)


async def test_upload_timeout_is_retried(tmp_path):
    """An autopilot that stops answering mid-upload times out; the retry verifies and the flight completes."""
    summary, h = await fly("upload_timeout", tmp_path)
    flown_ok(summary)
    nn = [e for e in h.of_kind("upload") if e["source"] == "nn"]
    assert nn[-1]["verified"]
    assert h.daemon.vehicle.last_verified_mission is not None
    auto_only_on_verified(h)
    same_mission_on_board(h)


# ---------------------------------------------------------------------------- the pilot


async def test_pilot_mode_change_stands_down_until_auto(tmp_path):
    """The pilot selects FBWA: pathguard sends nothing that flies the aircraft until AUTO is re-entered."""
    async with SimHarness(scenario("mode_override"), speedup=SPEEDUP, out_dir=tmp_path) as h:
        await h.wait_for("stand_down", timeout=60)
        sent = {k: h.sim.received[k] for k in ("COMMAND_LONG", "COMMAND_INT", "MISSION_COUNT",
                                               "MISSION_SET_CURRENT", "SET_MODE")}
        await asyncio.sleep(2.0)  # 50 s simulated with the pilot flying
        assert 5 == h.sim.truth.mode  # still FBWA: pathguard did not take it back
        assert sent == {k: h.sim.received[k] for k in sent}
        h.sim.set_mode(10)
        await h.wait_for("resume", timeout=10)
        assert await h.finished(timeout=90)
        summary = h.write_report()
    assert "FBWA" == h.of_kind("stand_down")[0]["mode"]
    assert "AUTO re-entered" == h.of_kind("resume")[0]["reason"]
    assert summary["completed"]
    assert not [e for e in after(h, "stand_down") if e["kind"] in ("decision", "reroute", "failsafe")]


# ---------------------------------------------------------------------------- epochs


async def test_a_stale_plan_never_flies(tmp_path):
    """Two obstacles in quick succession: every plan made active belongs to the newest epoch of its time."""
    summary, h = await fly(FAULTS.parent / "two_obstacles.toml", tmp_path)
    flown_ok(summary)
    assert newest_epoch_flies(h.events)
    assert len(h.of_kind("nn_active") + h.of_kind("sga_active")) >= 3
    assert 2 <= len({e["id"] for e in h.of_kind("obstacle")})


async def test_a_new_obstacle_while_a_replan_runs_cancels_it_and_the_newest_replan_flies(tmp_path):
    """The first replan is held slow (4 s wall, still answering), so tower 2 is met while it runs: the
    new epoch cancels that replan, its route never flies, the worker is not restarted, and the
    replan for the newer situation becomes the mission."""
    summary, h = await fly("replan_overtaken", tmp_path)
    flown_ok(summary)
    k = kinds(h)
    first = h.of_kind("replan_requested")[0]
    stale = first["epoch"]
    cancelled = [e for e in h.of_kind("replan_cancelled") if e["epoch"] == stale]
    assert 1 == len(cancelled) and cancelled[0]["current"] > stale
    between = h.events[k.index("replan_requested"):h.events.index(cancelled[0])]
    assert [e for e in between if e["kind"] == "obstacle" and e["epoch"] > stale], "a new obstacle came meanwhile"
    assert stale not in [e["epoch"] for e in h.of_kind("replan") + h.of_kind("sga_active")]
    newer = [e for e in h.of_kind("sga_active") if e["epoch"] > stale]
    assert newer, "the replan of the newer situation flew"
    assert 0 == summary["worker_restarts"] and not h.of_kind("worker_failed")
    assert newest_epoch_flies(h.events)


async def test_a_replan_answering_after_the_next_tp_flies_on_from_it(tmp_path):
    """The worker holds its answer 60 simulated s: the NN route takes the aircraft round the tower and on to
    the TP it rejoins at meanwhile. The replan visits that TP first too, so its route on from there replaces
    the NN route (checked by flying it; the NN route never was) and every TP is still taken once."""
    summary, h = await fly("replan_late", tmp_path)
    flown_ok(summary)
    at = h.events.index
    rejoined = h.of_kind("reroute")[0]["next_tp"]
    spliced = h.of_kind("replan_spliced")
    assert 1 == len(spliced) and [rejoined] == spliced[0]["reached"], spliced
    assert [] == h.of_kind("replan_discarded")
    reached = next(e for e in h.of_kind("tp_reached") if e["tp"] == rejoined)
    replan = next(e for e in h.of_kind("replan") if e["epoch"] == spliced[0]["epoch"])
    active = next(e for e in h.of_kind("sga_active") if e["epoch"] == spliced[0]["epoch"])
    assert at(reached) < at(replan) < at(spliced[0]) < at(active)
    sga = next(e for e in h.of_kind("upload") if e["source"] == "sga" and at(e) > at(spliced[0]))
    assert sga["items"] == spliced[0]["items"] + 3  # Home (seq 0), the route on, the pass over Home, the return
    assert replan["order"] == summary["tps_visited"]  # the NN route's first TP, then the replan's order on


async def test_an_initial_mission_that_never_verifies_fails_the_start(tmp_path):
    """Every upload of the first mission NACKed: the daemon never says ready nor arms, and fails with
    an error naming the outcome (the service manager restarts it) instead of flying nothing."""
    async with SimHarness(Path(FAULTS).parent / "no_obstacle.toml", speedup=SPEEDUP, out_dir=tmp_path) as h:
        h.sim.reject_mission_item(1, count=1000)
        assert not await h.finished(timeout=60)
        failed = h.of_kind("daemon_failed")
        armed = h.sim.truth.armed
    assert 1 == len(failed) and "could not be verified" in failed[0]["error"] and "rejected" in failed[0]["error"]
    assert [] == h.of_kind("ready") == h.of_kind("mission_started")
    assert not armed
