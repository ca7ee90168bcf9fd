"""The flown-path prediction: ArduPlane's guidance flying a mission's waypoints, against the simulator."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from pathguard.aircraft import Aircraft, turn_radius_m
from pathguard.cli import main
from pathguard.flight_model import SITL_WARMER_K, AircraftState, Wind, eas2tas
from pathguard.geodesy import LocalFrame
from pathguard.planning.flown import FlyingModel, predict_flown, predicted_m
from pathguard.sim.autopilot import DEFAULT_HOME
from pathguard.sim.mission import NAV_WAYPOINT, MissionItem, home_item
from pathguard.sim.params import Params
from pathguard.sim.vehicle import Mode, Vehicle

SITL_PLANE = FlyingModel(22.0, 65.0, 15.0, 0.75)  # ArduPlane SITL's plane.parm
SITL_AIRCRAFT = Aircraft(65.0, 22.0, 10.0, 30.0, 15.0)  # ... as read from it: ROLL_LIMIT_DEG, AIRSPEED_*, NAVL1_PERIOD
ACCEPT_M = 15.0


def test_a_straight_line_is_flown_as_drawn():
    wp = np.array([[0.0, 0.0], [300.0, 0.0], [600.0, 0.0]])
    p = predict_flown(wp, ACCEPT_M, SITL_PLANE)
    assert 600.0 - ACCEPT_M - 3.0 <= p.length_m <= 600.0
    assert math.isclose(p.time_s * SITL_PLANE.airspeed_m_s, p.length_m, rel_tol=0.01)
    assert np.isfinite(p.taken_m).all()


@pytest.mark.parametrize("speed", [10.0, 22.0])
def test_a_hairpin_costs_at_least_the_half_circle_the_turn_radius_allows(speed):
    """Out 300 m and straight back: no aircraft turns round in less than a half circle of its radius."""
    model = FlyingModel(speed, 65.0, 15.0, 0.75)
    wp = np.array([[0.0, 0.0], [300.0, 0.0], [0.0, 0.0]])
    p = predict_flown(wp, ACCEPT_M, model)
    bank_radius = turn_radius_m(speed, 65.0)
    assert p.length_m >= 2 * (300.0 - ACCEPT_M) + math.pi * bank_radius
    assert p.length_m >= 2 * (300.0 - ACCEPT_M) + math.pi * 0.5 * model.turn_radius_m() - 1.0
    # the faster aircraft's L1 turns wider than its bank limit would: the loop is the L1's
    assert model.turn_radius_m() >= bank_radius


# SITL's plane.parm at its cruise, and slowed to the 11.1 m/s a 40 m LIDAR protects: there stall prevention
# (AIRSPEED_MIN 10) leaves it 35.7 of its 65 degrees of bank.
@pytest.mark.parametrize("speed", [22.0, 11.1])
def test_the_prediction_is_what_the_simulated_autopilot_flies(speed):
    """The built-in ArduPlane flies the same hairpin-rich mission in AUTO: the distance from the first to
    the last waypoint taken agrees within 3 % (the prediction is the simulator's guidance, nothing else),
    the model banking as stall prevention allows at that airspeed (``FlyingModel.of``)."""
    frame = LocalFrame(*DEFAULT_HOME)
    rng = np.random.default_rng(3)
    wp = np.vstack([[0.0, 0.0], np.array([0.0, 300.0]) + rng.uniform(-250.0, 250.0, size=(12, 2))])
    v = _sitl_plane(frame, speed, wp[1] - wp[0])
    items = [home_item(*DEFAULT_HOME)]
    for k, (e, n) in enumerate(wp, start=1):
        lat, lon, _ = frame.to_geodetic([e, n])
        items.append(MissionItem(k, 6, NAV_WAYPOINT, 0, 1, 0.0, ACCEPT_M, 0.0, 0.0, round(float(lat) * 1e7),
                                 round(float(lon) * 1e7), 50.0))
    v.replace_mission(items)
    v.armed = True
    v.set_mode(Mode.AUTO)
    taken: dict[int, float] = {}
    flown, last = 0.0, (v.state.e_m, v.state.n_m)
    for _ in range(200_000):
        v.step(0.02, now_wall=0.0)
        flown += math.hypot(v.state.e_m - last[0], v.state.n_m - last[1])
        last = (v.state.e_m, v.state.n_m)
        for event in v.events:
            if event[0] == "reached":
                taken.setdefault(event[1], flown)
        v.events.clear()
        if len(wp) in taken:
            break
    # in the simulator's air: SITL's, warmer than the ISA the planner assumes
    plane = FlyingModel.of(SITL_AIRCRAFT, speed)
    air = dataclasses.replace(plane, tas_ratio=eas2tas(frame.alt_m + 50.0, SITL_WARMER_K))
    predicted = predict_flown(wp, ACCEPT_M, air)
    flown_between = taken[len(wp)] - taken[2]  # items 2 .. n: from the first TP taken to the last
    expected = predicted_m(predicted, 1, len(wp) - 1)
    polyline = float(np.hypot(*np.diff(wp[1:], axis=0).T).sum())
    assert expected > (1.15 if speed > 15 else 1.05) * polyline  # hairpins: loops flown
    assert flown_between == pytest.approx(expected, rel=0.03)


def _sitl_plane(frame: LocalFrame, speed: float, first_leg: np.ndarray) -> Vehicle:
    """The built-in autopilot with SITL's plane.parm, level at 50 m along ``first_leg`` at ``speed``."""
    params = Params()
    for name, value in (("AIRSPEED_CRUISE", speed), ("AIRSPEED_MIN", SITL_AIRCRAFT.airspeed_min_m_s),
                        ("AIRSPEED_MAX", 30.0), ("ROLL_LIMIT_DEG", 65.0), ("NAVL1_PERIOD", 15.0)):
        params.set(name, value)
    heading_cw = math.atan2(first_leg[0], first_leg[1])
    v = Vehicle(frame, params, Wind(), math.degrees(heading_cw))
    v.state = AircraftState(u_m=50.0, heading_rad=heading_cw, airspeed_m_s=speed, on_ground=False,
                            ve_m_s=speed * math.sin(heading_cw), vn_m_s=speed * math.cos(heading_cw))
    return v


def test_the_reflexs_circle_near_airspeed_min_is_predicted_as_wide_as_stall_prevention_flies_it():
    """SITL's plane at 10.5 m/s, 1.05 times its AIRSPEED_MIN: asked for its tightest circle (the reflex's hard
    turn), the built-in autopilot banks no more than the 25 degrees stall prevention leaves it. The prediction
    of that turn (each detour side's flight, the circle's own safety check) reaches as far ahead and aside as
    the simulator's within 5 %; flown at the 65-degree ROLL_LIMIT_DEG it came 15 % short."""
    from pathguard.planning.flown import TurnFirst, loiter_track

    frame = LocalFrame(*DEFAULT_HOME)
    speed = 10.5
    v = _sitl_plane(frame, speed, np.array([0.0, 1.0]))
    asked = turn_radius_m(speed, SITL_AIRCRAFT.bank_deg(speed))  # the circle the reflex asks for
    lat, lon, _ = frame.to_geodetic([asked, 0.0])  # tangent to the course (north), on the right
    v.armed = True
    assert v.reposition(float(lat), float(lon), 50.0, ccw=False, change_mode=True, radius_m=asked)
    track = []
    for _ in range(int(30.0 / 0.02)):
        v.step(0.02, now_wall=0.0)
        track.append((v.state.e_m, v.state.n_m))
    flown = np.array(track)
    model = dataclasses.replace(FlyingModel.of(SITL_AIRCRAFT, speed),
                                tas_ratio=eas2tas(frame.alt_m + 50.0, SITL_WARMER_K))
    assert model.bank_limit_deg == pytest.approx(25.0)
    predicted = loiter_track(TurnFirst((asked, 0.0), asked, True), model, start_xy=(0.0, 0.0),
                             start_heading_rad=math.pi / 2, dt_s=0.02)
    assert predicted[:, 1].max() == pytest.approx(flown[:, 1].max(), rel=0.05)  # ahead
    assert predicted[:, 0].max() == pytest.approx(flown[:, 0].max(), rel=0.05)  # aside


def test_plan_json_predicts_the_flight_of_each_algorithm(repo, tmp_path, capsys):
    """`plan --json` gives each algorithm's Euclidean length, predicted flown length and time for the
    configured aircraft; a faster aircraft is predicted to fly the same tour longer (wider turns)."""
    mission = repo / "config" / "missions" / "figure6.plan"
    fast = tmp_path / "fast.toml"
    fast.write_text("[aircraft]\nairspeed_m_s = 22.0\nbank_limit_deg = 65.0\nnavl1_period_s = 15.0\n")
    results = {}
    for name, extra in (("paper", []), ("fast", ["--config", str(fast)])):
        assert 0 == main(["plan", str(mission), "--algorithm", "all", "--seed", "1", "--out", str(tmp_path / name),
                          "--json", *extra])
        results[name] = json.loads(capsys.readouterr().out)
    assert 22.0 == results["fast"]["aircraft"]["airspeed_m_s"]
    for out in results.values():
        for r in out["algorithms"].values():
            assert r["euclidean_length_m"] == r["length_m"]
            assert r["predicted_flown_m"] > 0.9 * r["euclidean_length_m"]
            true_speed = out["aircraft"]["airspeed_m_s"] * out["aircraft"]["tas_ratio"]
            assert r["predicted_time_s"] == pytest.approx(r["predicted_flown_m"] / true_speed,
                                                          rel=0.02)
            assert 0 <= r["predicted_passed"] <= out["tps"]
        # the SGA's tour is improved for its flight: never flown longer than its polyline tour
        sga = out["algorithms"]["sga"]
        before = sga["polyline_tour"]
        assert sga["flown_moves"] >= 0 and before["predicted_flown_m"] >= sga["predicted_flown_m"]
        assert sorted(before["order"]) == sorted(sga["order"])
        # the mission files carry the acceptance radius the flight was predicted at
        assert sga["accept_m"] >= out["aircraft"]["acceptance_radius_m"]
        assert 0 <= sga["predicted_outside_acceptance"] <= out["tps"]
    for name, out in results.items():
        doc = json.loads((tmp_path / name / "mission.plan").read_text())
        radius = out["algorithms"]["sga"]["accept_m"]
        assert {radius} == {item["params"][1] for item in doc["mission"]["items"][:-1]}
        rows = [line.split("\t") for line in (tmp_path / name / "mission.waypoints").read_text().splitlines()[2:-1]]
        assert {radius} == {float(row[5]) for row in rows}
    paper, fast_sga = results["paper"]["algorithms"]["sga"], results["fast"]["algorithms"]["sga"]
    assert paper["order"] == fast_sga["order"]
    assert fast_sga["predicted_flown_m"] > paper["predicted_flown_m"]


def test_a_waypoint_behind_the_one_just_passed_is_still_flown_to():
    """Passing (0, 100) by its finish line 70 m to the side leaves the aircraft past the finish line of
    the leg on to (40, 100): ArduPlane tracks that leg from where the aircraft is, so the point is
    flown back to, where taking it at once would skip it."""
    pred = predict_flown(np.array([[0.0, 0.0], [0.0, 100.0], [40.0, 100.0], [40.0, 600.0]]), 15.0,
                         FlyingModel(10.0, 45.0, 15.0, 0.75), start_xy=(80.0, 85.0), start_heading_rad=math.pi / 2)
    assert not pred.reached[1]  # passed, far to the side
    assert pred.taken_m[2] - pred.taken_m[1] > 30.0


def test_a_flight_started_in_a_bank_rolls_on_into_that_turn_and_out_of_the_other():
    """A right turn onto a point abeam, flown from a right bank, from wings level and from a left bank: the
    turn already rolled in is round soonest, the one rolled the other way latest (what a detour's side flown
    from the aircraft's pose gets from the bank it is in)."""
    x8 = FlyingModel(10.0, 45.0, 15.0, 0.75)
    wp = np.array([[0.0, 0.0], [60.0, -10.0]])  # east of an aircraft heading north: a right turn

    def north_after(roll_deg: float) -> float:
        p = predict_flown(wp, ACCEPT_M, x8, start_heading_rad=math.pi / 2, dt_s=0.05, track_every_s=0.05,
                          start_roll_rad=math.radians(roll_deg), max_m=40.0)
        return float(p.track_xy[:, 1].max())  # how far on north the turn carries it before it comes round

    banked, level, other = north_after(35.0), north_after(0.0), north_after(-35.0)
    assert banked < level - 1.0 < other - 2.0, (banked, level, other)


def test_the_reflexs_hard_turn_flown_first_passes_what_is_ahead_wider_than_l1_alone():
    """An obstacle met 40 m ahead at 10 m/s, the detour's first temporary TP 45 degrees off: AUTO's L1 turns
    for it at ~20 degrees of bank, the GUIDED circle tangent to the course at the bank limit. The circle's
    flight passes the obstacle more than 3 m wider (5.7 against 9.6 m outside its keep-out), hands over once
    the course points at the TP, and is on its circle while it turns."""
    from pathguard.planning.flown import ALIGN_RAD, TurnFirst, course_error_rad
    from pathguard.planning.flyable import RouteCheck, flown_margin_m

    model = FlyingModel(10.0, 45.0, 17.0, 0.75)
    north = math.pi / 2
    temp = (-110.0 * math.sin(math.radians(45.0)), 110.0 * math.cos(math.radians(45.0)))
    points = np.array([[0.0, 0.0], temp, [-150.0, 300.0]])
    obstacle = [(0.0, 45.0, 5.0)]
    circle = TurnFirst.beside((0.0, 0.0), north, "left", turn_radius_m(10.0, 45.0))
    assert circle.center_xy == pytest.approx((-turn_radius_m(10.0, 45.0), 0.0)) and not circle.clockwise

    def margin(turn: TurnFirst | None) -> float:
        check = RouteCheck(model, ACCEPT_M, 10.0, start_xy=(0.0, 0.0), start_heading_rad=north, turn_first=turn)
        return flown_margin_m(points, check, obstacle, 400.0)

    assert margin(circle) > margin(None) + 3.0
    p = predict_flown(points, ACCEPT_M, model, start_heading_rad=north, start_xy=(0.0, 0.0), turn_first=circle,
                      dt_s=0.05, track_every_s=0.05)
    on_circle = np.hypot(*(p.track_xy[5:25] - np.array(circle.center_xy)).T)  # 0.25-1.25 s in
    assert np.all(on_circle < 2.5 * circle.radius_m)
    # where the turn handed over: the first step whose course points at the TP within ALIGN_RAD
    d = np.diff(p.track_xy, axis=0)
    errors = [course_error_rad(tuple(a), *v, temp) for a, v in zip(p.track_xy[1:], d, strict=True)]
    first = next(i for i, e in enumerate(errors) if e <= ALIGN_RAD)
    assert float(np.abs(np.diff(errors[first:first + 40])).max()) < math.radians(5.0)  # then flown straight at it
