"""The mission owner against the built-in autopilot over real MAVSDK: only a verified plan is in
force, a stale epoch's failed upload is not retried, the flown item survives a renumbering, and a
failed upload the link answered with LOITER is kept to retry at the item that was flown."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from dataclasses import dataclass

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.configuration import AutopilotConfig, Config, MissionConfig
from pathguard.decision.active_route import Leg, RoutePlan
from pathguard.decision.mission_owner import MissionOwner
from pathguard.link import Vehicle
from pathguard.link.state import PlaneMode
from pathguard.report.events import EventLog
from pathguard.service.sim_flight import free_udp_port
from pathguard.sim.autopilot import SimAutopilot


@dataclass
class Rig:
    vehicle: Vehicle
    sim: SimAutopilot


@pytest.fixture
async def sim_rig() -> AsyncIterator[Rig]:
    """Real MAVSDK over loopback UDP to the built-in autopilot."""
    port = free_udp_port()
    sim = SimAutopilot(f"udpout:127.0.0.1:{port}", warmup_s=0.5, speedup=4.0).start()
    url = f"udpin://127.0.0.1:{port}"
    vehicle = Vehicle(AutopilotConfig(url=url, connect_timeout_s=5.0, ready_timeout_s=15.0), MissionConfig())
    try:
        await vehicle.connect()
        yield Rig(vehicle, sim)
    finally:
        await vehicle.close()
        await asyncio.get_running_loop().run_in_executor(None, sim.stop)


def tour(owner: MissionOwner, epoch: int, *, takeoff: bool, alt: float | None = None) -> RoutePlan:
    legs = [Leg("tp", (0.0, 300.0), 0, alt), Leg("tp", (300.0, 300.0), 1, alt), Leg("tp", (300.0, 0.0), 2, alt)]
    return RoutePlan(epoch, "test", tuple(owner.framed(legs, takeoff=takeoff)))


def test_seq_in_maps_an_item_across_a_takeoff_more_or_less() -> None:
    """Item k of a mission with a takeoff is item k-1 without it, and back; always within 1..N."""
    owner = MissionOwner(Config(), vehicle=None, events=EventLog())
    with_takeoff = RoutePlan(0, "a", (Leg("takeoff", (0, 0)), Leg("tp", (1, 1), 0), Leg("return", (0, 0))))
    without = RoutePlan(0, "b", (Leg("tp", (1, 1), 0), Leg("return", (0, 0))))
    assert 1 == owner.seq_in(without, with_takeoff, 2)
    assert 2 == owner.seq_in(with_takeoff, without, 1)
    assert 1 == owner.seq_in(without, with_takeoff, 1)  # the takeoff itself: the first item after it
    assert 2 == owner.seq_in(without, with_takeoff, 99)


async def test_a_verified_plan_is_in_force_and_a_rejected_stale_one_is_not_retried(sim_rig: Rig) -> None:
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    events = EventLog()
    owner = MissionOwner(Config(), v, events)
    plan = tour(owner, 0, takeoff=True)
    assert await owner.activate(plan, takeoff=True)
    assert owner.plan is plan and owner.uploads == {"verified": 1}
    owner.epoch = 2  # a newer situation: this plan's failure is not worth a second attempt
    sim.reject_mission_item(2, mavlink.MAV_MISSION_ERROR, count=10)
    stale = tour(owner, 1, takeoff=False)
    assert not await owner.activate(stale)
    assert owner.plan is plan
    assert 1 == len([e for e in events.of_kind("upload") if e["epoch"] == 1])


async def test_keep_place_keeps_the_flown_item_across_a_renumbered_upload(sim_rig: Rig) -> None:
    """Flying item 3 of a mission with a takeoff; the same legs raised and without the takeoff: item 2."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    owner = MissionOwner(Config(), v, EventLog())
    old = tour(owner, 0, takeoff=True)
    assert await owner.activate(old, takeoff=True)
    await v.set_current_item(3)
    await v.wait_for(lambda s: s.mission_current == 3, 5.0, "item 3")
    await asyncio.sleep(1.0)  # MAVSDK may still resend that request under load: let it settle first
    new = tour(owner, 0, takeoff=False, alt=80.0)
    assert await owner.activate(new)
    await owner.keep_place(old, new)
    await v.wait_for(lambda s: s.mission_current == 2, 5.0, "item 2")
    assert await sim.async_wait_until(lambda t: t.mission_current == 2, 5.0)


async def flying_auto(rig: Rig, seq: int) -> MissionOwner:
    """An owner whose verified tour (with a takeoff) the armed aircraft flies in AUTO at item ``seq``."""
    v = rig.vehicle
    await v.wait_ready()
    owner = MissionOwner(Config(), v, EventLog())
    assert await owner.activate(tour(owner, 0, takeoff=True), takeoff=True)
    await v.arm()
    await owner.resume_auto(seq)
    await v.wait_for(lambda s: s.custom_mode == PlaneMode.AUTO, 3.0, "AUTO")
    owner.auto_seq = seq
    return owner


async def fails_into_loiter(rig: Rig, owner: MissionOwner, plan: RoutePlan) -> None:
    """``plan``'s upload and the fallback NACKed in AUTO: the link switches to LOITER."""
    rig.vehicle.last_verified_mission = None  # nothing to fall back on
    rig.sim.reject_mission_item(2, mavlink.MAV_MISSION_ERROR, count=100)
    assert not await owner.activate(plan)
    await rig.vehicle.wait_for(lambda s: s.custom_mode == PlaneMode.LOITER, 3.0, "LOITER")


async def test_a_failed_upload_that_the_link_answered_with_loiter_is_kept_to_retry(sim_rig: Rig) -> None:
    """In AUTO, every upload and the fallback NACKed: the link switches to LOITER, and the owner keeps
    the plan as pending with the item being flown, renumbered for the new plan."""
    owner = await flying_auto(sim_rig, 3)
    new = tour(owner, 0, takeoff=False, alt=80.0)
    await fails_into_loiter(sim_rig, owner, new)
    assert owner.link_loitered()
    assert owner.pending is not None and (new, 2) == owner.pending


async def test_a_failed_upload_in_auto_while_a_whole_route_waits_keeps_that_route_to_resume_auto(
        sim_rig: Rig) -> None:
    """The NN head flies in AUTO and the whole NN route waits to extend it (pending with no item); the
    SGA upload fails and the link answers with LOITER: the whole route is kept to upload with the item
    being flown, so the retry resumes AUTO instead of extending in LOITER."""
    owner = await flying_auto(sim_rig, 2)
    whole = tour(owner, 0, takeoff=True, alt=60.0)
    owner.pending = (whole, None)
    await fails_into_loiter(sim_rig, owner, tour(owner, 0, takeoff=False, alt=80.0))
    assert (whole, 2) == owner.pending


async def test_a_mission_the_link_finds_changed_after_a_reboot_is_put_back_by_the_owner(sim_rig: Rig) -> None:
    """The autopilot reboots and loses its mission: the link reports the change, and the owner (alone)
    uploads the plan in force again, verified; with nothing new reported it uploads nothing."""
    v, sim = sim_rig.vehicle, sim_rig.sim
    await v.wait_ready()
    events = EventLog()
    owner = MissionOwner(Config(), v, events)
    plan = tour(owner, 0, takeoff=False)
    assert await owner.activate(plan)
    assert not await owner.restore_changed()  # nothing reported: nothing to mend
    sim.reboot(down_s=2.5)
    # The link may tell the silence as a link loss before (or instead of) the reboot: either check finds it.
    await v.wait_for(lambda _s: any(r["outcome"] == "changed" for r in v.recoveries), 12.0,
                     "the lost mission found after the reboot")
    cause = [r["cause"] for r in v.recoveries if r["outcome"] == "changed"][-1]  # the one the owner mends for
    assert cause in ("reboot", "link") and not v.mission_on_vehicle_verified
    assert await owner.restore_changed()
    assert v.mission_on_vehicle_verified and owner.plan.legs == plan.legs
    assert len(owner.items(list(plan.legs), takeoff=False)) == len(sim.mission_items())
    assert [(cause, True)] == [(e["cause"], e["verified"]) for e in events.of_kind("mission_restored")]
    assert not await owner.restore_changed()  # mended: not uploaded again
    assert 2 == events.counts["upload"]


def test_in_the_daemon_only_the_mission_owner_changes_the_mission_on_board() -> None:
    """No daemon module but the mission owner (and the link it drives) uploads, sets the current item
    or switches to AUTO; the CLI's `pathguard upload` and the link bench are tools of their own."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "daemon"
    calls = re.compile(r"\b(?:vehicle|self\.vehicle|v)\.(upload_mission|set_current_item|resume_auto|start_mission)\(")
    allowed = {"decision/mission_owner.py", "commands/upload.py", "bench/link.py"}
    found = {str(p.relative_to(root)) for p in root.rglob("*.py") if calls.search(p.read_text())
             and not str(p.relative_to(root)).startswith("link/")}
    assert found <= allowed, found - allowed
    assert "decision/mission_owner.py" in found


def test_a_raised_plan_keeps_its_legs_once_each_at_the_new_altitude() -> None:
    """The failsafe's raised copy of a plan flown from the ground: no takeoff item, every waypoint and
    the pass over Home at the new altitude, the Home pass at the end not doubled, and lowering it
    again gives back the same legs at cruise."""
    owner = MissionOwner(Config(), vehicle=None, events=EventLog())
    plan = tour(owner, 0, takeoff=True)
    raised = owner.at_altitude(plan, 80.0, "failsafe")
    kept = [leg for leg in plan.legs if leg.role != "takeoff"]
    assert [(leg.role, leg.xy, leg.tp) for leg in kept] == [(leg.role, leg.xy, leg.tp) for leg in raised.legs]
    assert all(leg.alt_m == 80.0 for leg in raised.legs if leg.role != "return")
    lowered = owner.at_altitude(raised, Config().mission.cruise_alt_m, "failsafe_cleared")
    assert [(leg.role, leg.xy) for leg in lowered.legs] == [(leg.role, leg.xy) for leg in raised.legs]
    assert 1 == owner.seq_in(raised, plan, 2)  # the first leg after the takeoff is item 1 of the copy


def test_a_reloaded_config_reaches_every_part_of_the_decision_task() -> None:
    """SIGHUP replaces DecisionTask.cfg: the failsafe's action and raise (live settings) follow."""
    from dataclasses import replace

    import numpy as np

    from pathguard.decision.task import DecisionTask

    task = DecisionTask(Config(), vehicle=None, reader=None, worker=None, events=EventLog(),
                        tps_xy=np.zeros((0, 2)), labels=[])
    new = Config()
    new = replace(new, avoidance=replace(new.avoidance, lidar_failsafe="rtl", failsafe_raise_m=45.0))
    task.cfg = new
    assert ("rtl", new.mission.cruise_alt_m + 45.0) == (task.lidar_failsafe.cfg.avoidance.lidar_failsafe,
                                                       task.lidar_failsafe.raised_alt_m)
    assert task.mission.cfg is new


def test_a_takeoff_with_a_known_heading_gets_the_turn_back_over_home_decided() -> None:
    """Flown from the ground with the takeoff heading known, the mission gets a point after NAV_TAKEOFF on the
    side away from the first TP (left when the first TP lies on the takeoff line), then the pass over Home;
    with no heading, or no takeoff, it has none."""
    from types import SimpleNamespace

    from pathguard.aircraft import Aircraft

    owner = MissionOwner(Config(), vehicle=SimpleNamespace(aircraft=Aircraft()), events=EventLog())
    legs = [Leg("tp", (300.0, 300.0), 0), Leg("tp", (0.0, 300.0), 1)]
    framed = owner.framed(legs, takeoff=True, takeoff_heading_deg=0.0)
    assert ["takeoff", "detour", "home", "tp", "tp", "home", "return"] == [leg.role for leg in framed]
    turn = framed[1].xy
    assert turn[0] < -40.0 < 150.0 < turn[1]  # ahead of the climb-out and to the left: the first TP is right
    east = owner.framed([Leg("tp", (-300.0, 300.0), 0)], takeoff=True, takeoff_heading_deg=0.0)[1].xy
    assert east[0] == pytest.approx(-turn[0]) and east[1] == pytest.approx(turn[1])
    for dead_ahead in (0.3, 179.7):  # the first TP on the line ahead, then astern: left either way
        first = owner.framed([Leg("tp", (0.0, 300.0), 0)], takeoff=True, takeoff_heading_deg=dead_ahead)[1].xy
        h = math.radians(dead_ahead)
        assert first[0] * math.cos(h) - first[1] * math.sin(h) < -40.0  # left of the takeoff line
    assert "detour" not in [leg.role for leg in owner.framed(legs, takeoff=True)]
    assert "detour" not in [leg.role for leg in owner.framed(legs, takeoff=False, takeoff_heading_deg=0.0)]
