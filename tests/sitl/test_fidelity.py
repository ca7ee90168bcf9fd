"""`pathguard bench fidelity`: the built-in simulator measured against ArduPlane SITL."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pathguard.bench.fidelity import _circle_fit, compare, fly, physics, same_fraction_m, track_distance_m


def samples(xy: np.ndarray, dt: float = 0.1) -> np.ndarray:
    n = len(xy)
    return np.column_stack([np.arange(n) * dt, xy[:, 0], xy[:, 1], np.full(n, 50.0), np.zeros(n), np.full(n, 10.0)])


def test_track_distance_matches_points_by_along_track_progress():
    """Two tracks along the same line, sampled differently, are 0 m apart; shifted 7 m sideways, 7 m."""
    a = samples(np.column_stack([np.zeros(50), np.linspace(0, 500, 50)]))
    b = samples(np.column_stack([np.zeros(200), np.linspace(0, 500, 200)]))
    assert 0.0 == pytest.approx(track_distance_m(a, b)["p95"], abs=0.1)
    shifted = b.copy()
    shifted[:, 1] += 7.0
    assert {"p50": 7.0, "p95": 7.0, "max": 7.0} == track_distance_m(a, shifted)


def test_a_track_a_little_longer_is_not_counted_apart_but_a_loop_elsewhere_is():
    """The same path with 30 m more of it before the start is 0 m apart but for those 30 m (the fraction-matched
    distance counts the offset all along); a 60 m wide detour in the middle of one is ~60 m apart."""
    line = np.column_stack([np.zeros(200), np.linspace(0, 2000, 200)])
    longer = samples(np.vstack([np.column_stack([np.zeros(4), np.linspace(-30, -7.5, 4)]), line]))
    a = samples(line)
    assert 0.0 == pytest.approx(track_distance_m(a, longer)["p95"], abs=0.5)
    assert same_fraction_m(a, longer)["p50"] > 10.0
    bent = line.copy()
    bent[90:110, 0] = 60.0
    assert 55.0 < track_distance_m(a, samples(bent))["max"] <= 60.0


def test_turn_radius_is_fitted_from_the_flown_circle():
    """A flown arc of radius 49 m at the bank limit gives 49 m."""
    angle = np.linspace(0.0, math.pi, 60)
    assert 49.0 == pytest.approx(_circle_fit(np.column_stack([49 * np.cos(angle) + 3, 49 * np.sin(angle) - 8])))
    s = samples(np.column_stack([49 * np.cos(angle), 49 * np.sin(angle)]))
    s[:, 4] = 45.0
    flown = {"samples": s, "bank_limit_deg": 45.0, "takeoff_alt_m": 30.0, "events": []}
    assert 49.0 == pytest.approx(physics(flown)["turn_radius_m"], abs=0.1)


def test_the_turn_after_the_takeoff_is_told_by_its_side():
    """The first bank past 20 degrees once near the takeoff height: right for positive roll, left for negative;
    a bank on the takeoff run does not count."""
    s = samples(np.column_stack([np.zeros(60), np.linspace(0, 300, 60)]))
    s[:, 3] = np.linspace(0.0, 40.0, 60)
    s[5, 4] = 30.0  # low, on the climb
    s[50:, 4] = -35.0
    flown = {"samples": s, "bank_limit_deg": 45.0, "takeoff_alt_m": 30.0, "events": []}
    assert "left" == physics(flown)["takeoff_turn"]
    s[50:, 4] = 35.0
    assert "right" == physics(flown)["takeoff_turn"]
    s[:, 4] = 0.0
    assert physics(flown)["takeoff_turn"] is None


@pytest.mark.sitl
@pytest.mark.slow
async def test_no_obstacle_means_the_same_on_both_and_the_physics_is_measured(sitl_binary):
    """The same scenario on both simulators has the same outcome, and each flight's turn radius,
    climb rate, takeoff distance and upload time per item are measured."""
    builtin = await fly("no_obstacle", 25.0, None)  # the built-in simulator keeps 25x
    sitl = await fly("no_obstacle", 15.0, str(sitl_binary))  # SITL keeps 15x beside the daemon (measured 15.1)
    row = compare("no_obstacle", builtin, sitl)
    assert row["targets_met"]["same_outcome"], row
    # On ArduPlane, as for the other shipped scenarios (test_scenarios_on_sitl.py): complete, nothing decided.
    flown = sitl["summary"]
    assert (True, 0, True) == (flown["completed"], flown["collisions"], flown["home_reached"]), flown
    assert flown["tps_planned"] == len(flown["tps_visited"])
    assert ({}, True, True) == tuple(flown["autopilot_setup"][k] for k in ("failed", "sitl", "heading_ok"))
    assert not [e for e in sitl["events"] if e["kind"] == "decision"]
    for side in ("builtin", "sitl"):
        measured = row[side]
        assert all(measured[k] is not None for k in ("turn_radius_m", "climb_rate_m_s", "takeoff_distance_m",
                                                     "upload_ms_per_item")), measured
    assert row["track_m"]["p95"] is not None
    # pathguard sets TKOFF_OPTIONS bit 0 on both, so TECS holds the airspeed in the climb-out: 200 m past 10 m
    # SITL flew 14.9 m/s and the built-in 14.8 (at full throttle, with takeoff_airspeed_hold off: 21.4 and 24.4)
    for flight in (builtin, sitl):
        told = [e for e in flight["events"] if e["kind"] == "takeoff_throttle"]
        assert [(True, True)] == [(e["tecs"], e["set_by_pathguard"]) for e in told], told
    assert row["builtin"]["climb_out_m_s"] < 18.5 and row["sitl"]["climb_out_m_s"] < 18.5, row
    assert abs(row["builtin"]["climb_out_m_s"] - row["sitl"]["climb_out_m_s"]) < 3.5, row
    # The turn back over Home after the climb-out is decided by the mission's point beside it: the same on both.
    assert row["builtin"]["takeoff_turn"] in ("left", "right"), row
    assert row["builtin"]["takeoff_turn"] == row["sitl"]["takeoff_turn"], row
