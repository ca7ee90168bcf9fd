"""The tour's progress from the link's states: TPs passed once, inferred from MISSION_CURRENT when a
MISSION_ITEM_REACHED was lost, and the tour closed only at Home with every TP passed."""

from __future__ import annotations

from dataclasses import replace

from pathguard.decision.active_route import Leg, RoutePlan
from pathguard.decision.progress import TourProgress
from pathguard.link.state import Home, PlaneMode, VehicleState
from pathguard.report.events import EventLog

# seq 1 TP A, 2 a temporary TP, 3 TP B, 4 TP C, 5 over Home
PLAN = RoutePlan(0, "test", (Leg("tp", (0.0, 300.0), 0), Leg("temp", (50.0, 320.0)), Leg("tp", (300.0, 300.0), 1),
                             Leg("tp", (300.0, 0.0), 2), Leg("return", (0.0, 0.0))))
AUTO = VehicleState(custom_mode=PlaneMode.AUTO, armed=True, home=Home(0.0, 0.0, 0.0), e_m=500.0, n_m=500.0)


def reached(s: VehicleState, seq: int) -> VehicleState:
    return replace(s, last_item_reached=seq, items_reached=s.items_reached + 1)


def test_an_item_reached_passes_its_tp_once_and_names_a_temporary_tp() -> None:
    events = EventLog()
    p = TourProgress(["A", "B", "C"], events)
    s = reached(AUTO, 1)
    assert p.on_item_reached(s, PLAN) is None
    assert p.on_item_reached(s, PLAN) is None  # the same message seen again: nothing new
    s = reached(s, 1)  # the same item reported twice: still one pass
    p.on_item_reached(s, PLAN)
    assert [0] == p.visited and [1, 2] == p.remaining
    temp = p.on_item_reached(reached(s, 2), PLAN)
    assert temp is not None and "temp" == temp.role
    assert ["A"] == [e["tp"] for e in events.of_kind("tp_reached")]
    assert 1 == len(events.of_kind("temporary_tp_reached"))


def test_tps_mission_current_moved_past_count_as_passed_in_auto_only() -> None:
    events = EventLog()
    p = TourProgress(["A", "B", "C"], events)
    p.infer(replace(AUTO, mission_current=1), PLAN)
    p.infer(replace(AUTO, mission_current=4, custom_mode=PlaneMode.GUIDED), PLAN)  # a detour: not the mission's
    assert [] == p.visited
    p.infer(replace(AUTO, mission_current=4), PLAN)  # on from item 1 to 4: A (1) and B (3) were passed
    assert [0, 1] == p.visited
    assert all(e["inferred"] for e in events.of_kind("tp_reached"))
    other = replace(PLAN, epoch=1)  # a new mission on board: its numbering says nothing about the old one's
    p.infer(replace(AUTO, mission_current=5), other)
    assert [0, 1] == p.visited


def test_the_tour_closes_at_home_with_every_tp_passed() -> None:
    events = EventLog()
    p = TourProgress(["A"], events)
    home = replace(AUTO, e_m=20.0, n_m=30.0)
    p.check_home(home)
    assert not p.completed.is_set()  # over Home with a TP still to pass: the tour goes on
    p.visited.append(0)
    p.check_home(replace(AUTO, e_m=200.0))
    assert not p.completed.is_set()
    p.check_home(home)
    assert p.completed.is_set() and p.home_reached and 1 == len(events.of_kind("home_reached"))
