"""Who flies the aircraft: a pilot's mode out of AUTO or GUIDED is a stand-down until AUTO comes back;
the mission's own RTL, the link's LOITER after a failed upload and a rebooted autopilot's boot mode are not."""

from __future__ import annotations

from dataclasses import replace

from pathguard.configuration import AutopilotConfig, Config, MissionConfig
from pathguard.decision.active_route import Leg, RoutePlan
from pathguard.decision.mission_owner import MissionOwner
from pathguard.decision.mode_arbiter import ModeArbiter
from pathguard.link import Vehicle
from pathguard.link.state import Home, PlaneMode, VehicleState
from pathguard.report.events import EventLog

FLYING = VehicleState(custom_mode=PlaneMode.AUTO, armed=True, home=Home(0.0, 0.0, 0.0), lat_deg=-35.0,
                      lon_deg=149.0, e_m=100.0, n_m=100.0, alt_rel_m=50.0, link_ok=True)


class Rig:
    """A mode arbiter over a real mission owner and an unconnected link (their mode bookkeeping only)."""

    def __init__(self, remaining: list[int]) -> None:
        self.events = EventLog()
        self.vehicle = Vehicle(AutopilotConfig(url="udpin://127.0.0.1:1"), MissionConfig())
        self.mission = MissionOwner(Config(), self.vehicle, self.events)
        self.mission.plan = RoutePlan(0, "test", (Leg("tp", (0.0, 300.0), 0), Leg("tp", (300.0, 300.0), 1),
                                                  Leg("return", (0.0, 0.0))))
        self.remaining = remaining
        self.take_overs = 0
        self.arbiter = ModeArbiter(self.mission, self.vehicle, self.events, lambda: self.remaining, self._taken)

    def _taken(self) -> None:
        self.take_overs += 1

    def mode(self, mode: int) -> None:
        self.arbiter.on_state(replace(FLYING, custom_mode=mode))

    def kinds(self) -> list[str]:
        return [e["kind"] for e in self.events.events if e["kind"] != "mode"]


def test_a_pilots_mode_stands_down_until_auto_is_selected_again() -> None:
    rig = Rig([0])
    rig.mode(PlaneMode.AUTO)
    assert rig.arbiter.flying(replace(FLYING))
    rig.mode(PlaneMode.FBWA)
    assert rig.arbiter.standing_down and 1 == rig.take_overs
    assert not rig.arbiter.flying(replace(FLYING))  # back in AUTO's state, but standing down: not ours
    rig.mode(PlaneMode.AUTO)
    assert not rig.arbiter.standing_down
    assert ["stand_down", "resume"] == rig.kinds()
    assert [("FBWA", "other"), ("AUTO", "other")] == [(e["mode"], e["by"]) for e in rig.events.of_kind("mode")][1:]


def test_pathguards_own_modes_are_no_takeover() -> None:
    rig = Rig([0])
    rig.mode(PlaneMode.AUTO)
    rig.mission.commanded_mode = PlaneMode.GUIDED
    rig.mode(PlaneMode.GUIDED)
    rig.vehicle.commanded_mode = PlaneMode.LOITER  # the link parked it after a failed upload
    rig.mode(PlaneMode.LOITER)
    assert not rig.arbiter.standing_down and 0 == rig.take_overs
    assert rig.arbiter.flying(replace(FLYING, custom_mode=PlaneMode.LOITER))


def test_the_missions_rtl_is_ours_but_an_rtl_with_tps_to_go_is_a_pilots() -> None:
    done = Rig([])
    done.mode(PlaneMode.AUTO)
    done.mode(PlaneMode.RTL)
    assert not done.arbiter.standing_down and done.arbiter.flying(replace(FLYING, custom_mode=PlaneMode.RTL))
    early = Rig([0, 1])
    early.mission.auto_seq = 1  # flying to the first TP: an RTL now is not the mission's
    early.mode(PlaneMode.AUTO)
    early.mode(PlaneMode.RTL)
    assert early.arbiter.standing_down


def test_a_reboot_is_told_and_its_boot_mode_is_no_pilots() -> None:
    rig = Rig([0])
    rig.mission.auto_seq = 1
    rig.mode(PlaneMode.AUTO)
    rig.vehicle.reboots = 1
    rig.mode(PlaneMode.MANUAL)  # ArduPlane boots in MANUAL
    assert 1 == rig.arbiter.reboot_resume and 1 == rig.take_overs and not rig.arbiter.standing_down
    assert ["autopilot_reboot"] == rig.kinds()


def test_a_flight_adopted_in_a_pilots_mode_stands_down() -> None:
    assert Rig([0]).arbiter.adopt(PlaneMode.FBWA)
    assert not Rig([0]).arbiter.adopt(PlaneMode.LOITER)  # perhaps pathguard's own failsafe
    assert not Rig([0]).arbiter.adopt(PlaneMode.AUTO)
