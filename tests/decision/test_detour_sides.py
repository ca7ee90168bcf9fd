"""Which side a detour takes when Table 1 leaves it open: each side flown from where the aircraft is, and a
turn that meets something new keeping its side only while what it turns round is still ahead."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pathguard.configuration import Config
from pathguard.decision.reroute import plan_reroute
from pathguard.decision.task import SIDE_BETTER_M, SIDE_REVERSE_M, DecisionTask, Manoeuvre
from pathguard.link.state import VehicleState
from pathguard.planning.flown import FlyingModel
from pathguard.report.events import EventLog
from pathguard.sensing.sweep import SectorState

NOW = 10.0


def task_with(obstacles: list[tuple[float, float, float]],
              tps: list[tuple[float, float]] | None = None) -> DecisionTask:
    tps_xy = np.array(tps or [], dtype=float).reshape(-1, 2)
    task = DecisionTask(Config(), vehicle=None, reader=None, worker=None, events=EventLog(), tps_xy=tps_xy,
                        labels=[f"TP{i + 1}" for i in range(len(tps_xy))], reading_clock=lambda: NOW, speedup=10.0)
    task.flying = FlyingModel(10.0, 45.0, 15.0, 0.75)
    task.obstacles.restore([{"id": i + 1, "x_m": x, "y_m": y, "radius_m": r, "base_m": 0.0, "top_m": 100.0}
                            for i, (x, y, r) in enumerate(obstacles)], NOW)
    return task


def flying(task: DecisionTask, e_m: float, n_m: float, heading_deg: float) -> VehicleState:
    """The aircraft at (``e_m``, ``n_m``) after a second flown on ``heading_deg`` at 10 m/s (the track the course
    is taken from)."""
    u = np.array([math.sin(math.radians(heading_deg)), math.cos(math.radians(heading_deg))])
    for dt in (-1.0, -0.5, 0.0):
        task.sightings.course(VehicleState(e_m=e_m + 10.0 * dt * u[0], n_m=n_m + 10.0 * dt * u[1]), NOW + dt)
    return VehicleState(e_m=e_m, n_m=n_m, alt_rel_m=50.0, heading_deg=heading_deg, groundspeed_m_s=10.0)


def flying_north(task: DecisionTask, n_m: float) -> VehicleState:
    return flying(task, 0.0, n_m, 0.0)


def clear_sweep(**blocked: bool) -> dict[str, SectorState]:
    """The five beams meeting nothing (no fan, no side in range), the named ones blocked."""
    return {n: SectorState(n, None, 0.0, True, blocked.get(n, False)) for n in ("head", "up", "down", "left", "right")}


def test_each_side_of_a_detour_is_flown_against_everything_mapped():
    """A tower on the nose 40 m ahead, and a wall's end off to the left: the left detour's flight swings into
    the wall's keep-out, the right one stays out of every keep-out (it grazes the tower's by 0.1 m)."""
    task = task_with([(0.0, 40.0, 8.0), (-70.0, 50.0, 10.0)])
    s = flying_north(task, 0.0)
    goal, north = np.array([[0.0, 200.0]]), np.array([0.0, 1.0])
    offset = task.cfg.avoidance.temp_tp_offset_m

    def detour(side: str, at: VehicleState = s) -> float:
        rr = plan_reroute((0.0, 0.0), 0.0, (0.0, 40.0, 23.0), goal, side, offset, course=north)
        return task._detour_margin(rr, goal, at, north, task._turn_circle(at, side, math.pi / 2))

    left, right = detour("left"), detour("right")
    assert left < -5.0 and right > -1.0, (left, right)
    # flown at the speed over the ground: a tailwind's wider turn goes deeper in
    assert detour("left", VehicleState(e_m=0.0, n_m=0.0, heading_deg=0.0, groundspeed_m_s=16.0)) < left
    task.flying = None  # no model of the aircraft's flight: nothing to compare
    assert math.isinf(detour("left"))


def test_a_turn_keeps_its_side_round_its_barrier_and_while_what_it_turns_round_is_ahead():
    tower, beyond, link = 1, 2, 3
    task = task_with([(0.0, 40.0, 8.0), (-40.0, 120.0, 10.0), (20.0, 60.0, 10.0)])
    turn = Manoeuvre("turn", 1, {tower}, NOW, side="left")
    by_id = {o.id: o for o in task.obstacles.obstacles}
    # short of the tower: the other side would cross it
    assert task._same_turn(turn, by_id[beyond], flying_north(task, 10.0))
    # past it (abeam and behind): something new beyond is a new situation ...
    assert not task._same_turn(turn, by_id[beyond], flying_north(task, 60.0))
    # ... but not what joins it with no gap the aircraft could fly through (a wall's next link)
    assert task._same_turn(turn, by_id[link], flying_north(task, 60.0))


def test_a_turn_that_meets_a_wall_end_mapped_as_part_of_its_barrier_still_flies_the_other_side():
    """tower_before_wall_end as a failing flight met it: the turn left round a tower (mapped 14.6 m) swings
    onto a tall wall's end (the up beam's return) 51 m beyond it, mapped 27 m from the tower's edge: too near
    to pass between, so one barrier, whose side the turn kept (left, along the face: that flight collided at
    -1.17 m). Flown both ways, the right round the tower stays out; the left runs into the wall end's
    keep-out. Where the other side runs into a keep-out as well, the turn in force is not reversed (bench
    avoid seed 3 was reversed so, -4.1 against -10.9 m, into the wall it was turning along)."""
    tower, wall_end = (0.0, 0.0, 14.6), (19.7, 50.8, 10.0)

    def detour(e_m: float, n_m: float, heading_deg: float, **blocked: bool) -> tuple[str, int, dict[str, float]]:
        task = task_with([tower, wall_end], tps=[(45.0, -30.0), (167.7, -188.0), (267.7, 116.9)])
        s = flying(task, e_m, n_m, heading_deg)
        task.manoeuvre = Manoeuvre("turn", 1, {1}, NOW, side="left", next_tp=2)
        assert 2 in task._barrier({1})  # mapped as one barrier with the tower
        sweep = clear_sweep(head=True, **blocked)
        row = task.table.decide({n: b.blocked for n, b in sweep.items()})
        wall = next(o for o in task.obstacles.obstacles if o.id == 2)
        rr, flown, _ = task._plan_detour(row, {1, 2}, sweep, s, wall, task.remaining, "left")
        return rr.side, rr.next_tp, flown

    # west of the tower, heading on for the wall's end
    side, next_tp, flown = detour(-10.0, 22.0, 80.0)
    assert "right" == side and flown["right"] > flown["left"] + SIDE_BETTER_M and flown["left"] < -5.0, flown
    assert flown["right"] >= -SIDE_REVERSE_M
    assert 0 == next_tp  # round the tower's far side to TP1, not on to the TP the left turn was for
    # just north of the tower: the right runs into the tower's keep-out too, and the left turn goes on
    side, next_tp, flown = detour(0.0, 30.0, 75.0)
    assert "left" == side and -SIDE_REVERSE_M > flown["right"] > flown["left"] + SIDE_BETTER_M, flown
    # Table 1's side (the right beam blocked too: turn left) stands, and nothing is flown for it
    side, next_tp, flown = detour(-10.0, 22.0, 80.0, right=True)
    assert "left" == side and not flown


def test_the_reflexs_hard_turn_circles_beside_the_course_only_where_circling_on_stays_clear():
    """The GUIDED turn's circle is tangent to the course on the detour's side (so ArduPlane flies it at the bank
    it needs). Should the daemon stop mid-turn, the aircraft circles on it: a side beam's return 12 m to the left
    (a wall beside, as right_turn's) is within half the safety radius of the right-hand circle flown round, so
    the reflex goes to the temporary TP instead; surface overrides never circle."""
    from pathguard.aircraft import turn_radius_m

    task = task_with([(0.0, 60.0, 8.0)])
    s = flying_north(task, 0.0)
    north = math.pi / 2
    right = task._turn_circle(s, "right", north, clear_sweep(head=True))
    left = task._turn_circle(s, "left", north, clear_sweep(head=True))
    r = turn_radius_m(10.0, 45.0)
    assert right is not None and right.clockwise and right.center_xy == pytest.approx((r, 0.0))
    assert left is not None and not left.clockwise and left.center_xy == pytest.approx((-r, 0.0))
    walled = clear_sweep(head=True, left=True)
    walled["left"] = SectorState("left", 12.0, 0.0, True, True)
    assert task._turn_circle(s, "right", north, walled) is None
    task.cfg = replace(task.cfg, avoidance=replace(task.cfg.avoidance, actuation="rc_override"))
    assert task._turn_circle(s, "right", north, clear_sweep(head=True)) is None


def crabbed_north(task: DecisionTask, wind_east_m_s: float, **reading: float) -> VehicleState:
    """Tracking north at 10 m/s through the air, the nose turned into a wind blowing toward the east."""
    flying_north(task, 0.0)
    ground = math.sqrt(100.0 - wind_east_m_s ** 2)
    nose = -math.degrees(math.asin(wind_east_m_s / 10.0)) % 360.0
    values = dict(e_m=0.0, n_m=0.0, alt_rel_m=50.0, heading_deg=nose, course_deg=0.0, groundspeed_m_s=ground,
                  airspeed_m_s=10.0, roll_deg=0.0)
    values.update(reading)
    return VehicleState(**values)


@pytest.mark.parametrize("wind", [3.0, 5.0])
def test_a_detour_is_flown_in_the_wind_the_telemetry_tells_so_the_upwind_side_passes_wider(wind):
    """A tower on the track 45 m ahead, a wind from the west: the telemetry's ground velocity less the air's along
    the nose tells it (``VehicleState.wind_en``), and each side's flight drifts with it. Turning upwind the
    circle is tighter over the ground and passes wider; turning downwind it is carried toward the tower. Flown
    as before (in still air, at the speed over the ground, from the course) the two came out alike."""
    goal, north = np.array([[0.0, 300.0]]), np.array([0.0, 1.0])

    def margins(s: VehicleState) -> dict[str, float]:
        task = task_with([(0.0, 45.0, 10.0)])
        at = crabbed_north(task, wind, **{k: getattr(s, k) for k in ("airspeed_m_s", "roll_deg")})
        offset = task.cfg.avoidance.temp_tp_offset_m
        out = {}
        for side in ("left", "right"):
            rr = plan_reroute((0.0, 0.0), 0.0, (0.0, 45.0, 25.0), goal, side, offset, course=north)
            out[side] = task._detour_margin(rr, goal, at, north, task._turn_circle(at, side, math.pi / 2))
        return out

    s = crabbed_north(task_with([]), wind)
    assert s.wind_en() == pytest.approx((wind, 0.0), abs=1e-9)
    told = margins(s)
    assert told["left"] > told["right"] + 0.5 * wind, told
    # without an airspeed reading no wind is known: the old flight, one side as good as the other
    untold = margins(replace(s, airspeed_m_s=math.nan))
    assert untold["left"] == pytest.approx(untold["right"], abs=0.1), untold
    # banked, the nose is no measure of the air's course: no estimate from that snapshot
    assert replace(s, roll_deg=30.0).wind_en() is None


def test_a_turn_in_force_is_reversed_only_where_its_own_flight_comes_near_what_is_mapped():
    """The turn left round a tower meets more beyond it, 63 m on: flown on, the left turn passes it by ~9 m
    (6 m inside its keep-out), the right would stay out. A reversal is flown from a bank the other way and
    predicted on a map still being found, whose unseen part lies across the nose (bench avoid seed 100: two
    turns predicted to pass low buildings by 12.6 and 7.3 m were reversed for sides predicted a few metres
    better, and both collided), so the turn goes on; it is reversed where it would come within
    TURN_KEPT_CLEARANCE_M of what is mapped (the first case of the test above: 1.6 m)."""
    from pathguard.decision.task import TURN_KEPT_CLEARANCE_M

    task = task_with([(0.0, 0.0, 14.6), (25.7, 62.8, 10.0)], tps=[(45.0, -30.0), (167.7, -188.0), (267.7, 116.9)])
    s = flying(task, -10.0, 22.0, 80.0)
    task.manoeuvre = Manoeuvre("turn", 1, {1}, NOW, side="left", next_tp=2)
    sweep = clear_sweep(head=True)
    row = task.table.decide({n: b.blocked for n, b in sweep.items()})
    beyond = next(o for o in task.obstacles.obstacles if o.id == 2)
    rr, flown, _ = task._plan_detour(row, {1, 2}, sweep, s, beyond, task.remaining, "left")
    cap = task.cfg.avoidance.safety_radius_m
    assert flown["right"] > flown["left"] + SIDE_BETTER_M and flown["right"] >= -SIDE_REVERSE_M, flown
    assert flown["left"] + cap > TURN_KEPT_CLEARANCE_M, flown  # clear of the body, inside the keep-out
    assert "left" == rr.side, flown
