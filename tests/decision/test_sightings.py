"""What the beams see, into the obstacle map: a blocked sweep names each obstacle once and opens an
epoch for it; returns are mapped only when held for two ticks and only in flight; a mapped obstacle
on the track ahead within the block distance is found, one behind or already answered is not."""

from __future__ import annotations

import numpy as np
import pytest

from pathguard.configuration import Config
from pathguard.decision.obstacle_map import ObstacleMap
from pathguard.decision.sightings import Sightings, fan_side
from pathguard.link.state import VehicleState
from pathguard.report.events import EventLog
from pathguard.sensing.sweep import Ray, SectorState, SensorHealth, Sweep

NORTH = VehicleState(e_m=0.0, n_m=0.0, alt_rel_m=50.0, heading_deg=0.0, roll_deg=0.0, pitch_deg=0.0)
HEALTH = SensorHealth(True, True, 500.0, 0.0, {}, 0, ())


def sweep(**ranges: float | None) -> Sweep:
    """A sweep with the given sectors' returns, blocked inside 40 m."""
    sectors = {name: SectorState(name, ranges.get(name), 0.0, True, (ranges.get(name) or 1e9) < 40.0)
               for name in ("head", "left", "right", "up", "down")}
    return Sweep(1, 0.0, 0.0, sectors, HEALTH)


class Rig:
    def __init__(self) -> None:
        self.events, self.epoch, self.held = EventLog(), 0, []
        self.map = ObstacleMap()
        self.sightings = Sightings(Config().lidar, self.map, self.events, self._open, lambda k, f: self.held.append(k))

    def _open(self) -> int:
        self.epoch += 1
        return self.epoch


def test_a_blocked_head_names_its_obstacle_once_and_opens_one_epoch() -> None:
    rig = Rig()
    ids = rig.sightings.localize(sweep(head=30.0), NORTH, 0.0)
    again = rig.sightings.localize(sweep(head=29.0), NORTH, 0.1)
    assert ids == again and 1 == len(ids)
    assert 1 == rig.epoch and ["obstacle"] == rig.held  # held for after the reflex, not emitted
    assert [] == rig.events.of_kind("obstacle")
    assert next(iter(ids)) == rig.sightings.head_obstacle
    (o,) = rig.map.obstacles
    assert abs(o.y_m - 30.0) < o.radius_m + 1.0  # straight ahead, north


def test_a_return_taken_with_the_pointer_aimed_is_mapped_along_its_own_ray() -> None:
    """Head aimed 30 degrees right of the nose (a crab): its return at 30 m lies north-north-east, not
    straight ahead of the nose."""
    rig = Rig()
    aimed = sweep(head=30.0)
    aimed.sectors["head"] = SectorState("head", 30.0, 0.0, True, True, azimuth_deg=30.0)
    rig.sightings.localize(aimed, NORTH, 0.0)
    (o,) = rig.map.obstacles
    bearing = np.degrees(np.arctan2(o.x_m, o.y_m))
    assert abs(bearing - 30.0) < 3.0, (o.x_m, o.y_m)


def fanned(left: float | None, centre: float | None, right: float | None) -> Sweep:
    """A sweep whose head fan (-12, 0, +12 degrees) met what is given, blocked inside 40 m."""
    out = sweep(head=centre)
    rays = (Ray(-1, -12.0, left), Ray(0, 0.0, centre), Ray(1, 12.0, right))
    out.sectors["head"] = SectorState("head", centre, 0.0, True, (centre or 1e9) < 40.0, azimuth_deg=0.0, rays=rays)
    return out


def test_the_fan_tells_the_side_an_obstacle_comes_toward_the_aircraft_on() -> None:
    # The nose meets a tower's flank; left of it the beam meets its body nearer: pass it on the right.
    assert "right" == fan_side(fanned(27.0, 31.0, None))
    assert "left" == fan_side(fanned(None, 31.0, 27.5))
    assert "right" == fan_side(fanned(27.0, 30.0, 33.0))  # a wall angled across: parallel to it sooner that way
    assert "left" == fan_side(fanned(33.2, 30.1, 27.0))
    assert fan_side(fanned(30.5, 30.0, 30.4)) is None  # square on: either way
    # A round tower met near its front, a metre off its centre: its sides curve away from the nose's return,
    # one fan ray misses it, and nothing says which way round is better (the route's TP does).
    assert fan_side(fanned(33.2, 30.0, None)) is None
    assert fan_side(fanned(34.0, 30.0, 36.5)) is None
    assert fan_side(fanned(None, 31.0, None)) is None  # something narrow on the nose
    assert fan_side(fanned(27.0, None, 27.2)) is None  # both sides alike, the nose through a gap
    assert fan_side(sweep(head=30.0)) is None  # no fan


def test_a_blocked_head_maps_every_ray_of_its_fan() -> None:
    """Met at 30 m on the nose and 31 m left of it: both returns shape the one obstacle, which lies where
    they say, left of the nose, not centred on the nose's ray."""
    rig = Rig()
    rig.sightings.localize(fanned(31.0, 30.0, None), NORTH, 0.0)
    (o,) = rig.map.obstacles
    assert 2 == o.n_hits and o.x_m < 0.0


def test_each_ray_of_the_fan_is_mapped_when_held_two_ticks() -> None:
    rig = Rig()
    for t in (0.0, 0.1):  # the nose meets nothing; 12 degrees right a return at 35 m, held
        rig.sightings.map_returns(fanned(None, None, 35.0), NORTH, t, flying=True)
    (o,) = rig.map.obstacles
    assert abs(np.degrees(np.arctan2(o.x_m, o.y_m)) - 12.0) < 4.0


def test_returns_are_mapped_when_held_two_ticks_in_flight_only() -> None:
    rig = Rig()
    rig.sightings.map_returns(sweep(left=60.0), NORTH, 0.0, flying=True)
    assert not rig.map.obstacles  # one tick's return alone may be a spike
    rig.sightings.map_returns(sweep(left=61.0), NORTH, 0.1, flying=True)
    assert 1 == len(rig.map.obstacles) and 1 == len(rig.events.of_kind("obstacle_mapped"))
    assert 0 == rig.epoch  # mapped, not told: nothing steers for it yet
    ground = Rig()
    ground.sightings.map_returns(sweep(left=60.0), NORTH, 0.0, flying=False)
    ground.sightings.map_returns(sweep(left=60.0), NORTH, 0.1, flying=False)
    assert not ground.map.obstacles


def test_the_up_beams_return_ahead_maps_a_body_standing_from_the_ground_and_the_down_beams_does_not() -> None:
    """The up beam (45 degrees above the nose) meets a tall wall's face at 36 m: 25 m ahead and 25 m above.
    That face stands from the ground as far as anyone can tell, so it is mapped where the aircraft flies;
    a roof below, met by the down beam, is not in the way of level flight."""
    rig = Rig()
    for t in (0.0, 0.1):
        rig.sightings.map_returns(sweep(up=36.0, down=30.0), NORTH, t, flying=True)
    (o,) = rig.map.obstacles
    ahead = 36.0 * np.cos(np.radians(45.0))
    assert abs(o.x_m) < 1.0 and ahead < o.y_m < ahead + o.radius_m + 1.0  # behind the face, on the nose's line
    assert 0.0 == o.base_m and o.top_m > 50.0 + 36.0 * np.sin(np.radians(45.0))  # ground up, past the face seen
    assert ["up"] == [e["sector"] for e in rig.events.of_kind("obstacle_mapped")]
    course = np.array([0.0, 1.0])
    found = rig.sightings.on_track(NORTH, course, 40.0, set())
    assert found is not None and found[0].id == o.id  # on the track: the decision can act before the head meets it


def test_a_mapped_obstacle_on_the_track_ahead_is_found_within_reach() -> None:
    rig = Rig()
    rig.sightings.map_returns(sweep(left=60.0), NORTH, 0.0, flying=True)
    rig.sightings.map_returns(sweep(left=60.0), NORTH, 0.1, flying=True)
    (o,) = rig.map.obstacles
    course = np.array([0.0, 0.0])
    for t, n in ((0.0, 0.0), (0.5, 5.0), (1.0, 10.0)):  # the track over the ground: north
        course = rig.sightings.course(VehicleState(e_m=0.0, n_m=n), t)
    assert course is not None and np.allclose([0.0, 1.0], course)
    assert rig.sightings.on_track(NORTH, course, 100.0, set()) is None  # abeam, not ahead
    # The left beam looks 45 degrees off the nose: the track turned north-west runs into what it mapped.
    north_west = np.array([-1.0, 1.0]) / np.sqrt(2.0)
    found = rig.sightings.on_track(NORTH, north_west, 100.0, set())
    assert found is not None and found[0].id == o.id and 0.0 < found[1] <= 60.0 + 1e-9  # its edge: the hit itself
    assert rig.sightings.on_track(NORTH, north_west, 100.0, {o.id}) is None  # answered already
    assert rig.sightings.on_track(NORTH, north_west, 20.0, set()) is None  # beyond the block distance
    assert 1 == rig.epoch and ["obstacle"] == rig.held


def test_the_open_side_is_the_one_whose_beam_meets_nothing_or_meets_it_further_off() -> None:
    """A face the head saw that a side beam also meets runs on toward that side: the detour takes the other."""
    from pathguard.decision.sightings import open_side

    assert "left" == open_side(sweep(head=35.0, right=38.0))
    assert "right" == open_side(sweep(head=35.0, left=30.0, right=39.0))
    assert open_side(sweep(head=35.0)) is None  # no evidence either way: Table 1 / NN decides
    assert open_side(sweep(head=35.0, left=36.0, right=38.0)) is None  # a face square across: both alike


def test_a_blocked_sweep_no_reading_caused_is_aged_from_when_it_was_made():
    """The reader also publishes on health and timer updates (``reading_t`` None) and the head may still be
    blocked in them: a reroute started from one is timed from the sweep, not failed on the missing reading."""
    from dataclasses import replace

    from pathguard.decision.task import DecisionTask

    clock = iter([12.5, 12.5]).__next__
    task = DecisionTask(Config(), vehicle=None, reader=None, worker=None, events=EventLog(),
                        tps_xy=np.zeros((0, 2)), labels=[], reading_clock=clock, speedup=10.0)
    blocked = sweep(head=20.0)
    assert blocked["head"].blocked
    # 1.5 s of the reader's clock at 10x: 0.15 s of wall time
    assert task._reading_age_s(replace(blocked, t=11.0, reading_t=11.0)) == pytest.approx(0.15)
    assert task._reading_age_s(replace(blocked, t=12.0, reading_t=None)) == pytest.approx(0.05)


def test_a_climb_the_side_beams_see_more_of_the_wall_beside_is_the_same_climb():
    """Climbing over what the head sees, with the sides blocked by a wall's wings: when the side beams meet the
    wings further along (new obstacles, told, a newer epoch), the climb in force answers them too: no second
    climb flow, and the climb can still end (its epoch is the newest). A head sighting of something new does."""
    from dataclasses import replace

    from pathguard.decision.task import DecisionTask, Manoeuvre

    task = DecisionTask(Config(), vehicle=None, reader=None, worker=None, events=EventLog(),
                        tps_xy=np.zeros((0, 2)), labels=[], reading_clock=lambda: 10.0, speedup=10.0)
    started = []
    task._start_flow = lambda row, ids, *a, **k: started.append(set(ids))  # type: ignore[method-assign]
    first = sweep(head=38.0, left=13.0, right=13.0, up=None)
    assert task._decide(first, NORTH)
    assert 1 == len(started) and "climb" == task.table.decide(first.blocked).decision
    task.manoeuvre = Manoeuvre("climb", task.epoch, set(started[0]), 10.0, decision="climb")
    on = replace(NORTH, n_m=25.0)
    wings = sweep(head=13.0, left=35.0, right=35.0, up=None)  # 25 m on: the same head return, more beside
    assert not task._decide(wings, on)
    assert 1 == len(started)
    assert task.manoeuvre.epoch == task.epoch and len(task.manoeuvre.obstacles) == 5
    beyond = sweep(head=39.0, left=35.0, right=35.0, up=None)  # the head meets something else
    assert task._decide(beyond, on)
    assert 2 == len(started)
