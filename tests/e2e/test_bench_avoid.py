"""`pathguard bench avoid`: the seeded layout generator's guarantees, and the bench's JSON contract."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from pathguard.bench.avoid import (
    CRUISE_ALT_M,
    HOME_CLEAR_M,
    KINDS,
    MIN_SPACING_M,
    TAKEOFF_RUN_M,
    generate,
)
from pathguard.planning import plan_tour
from pathguard.sim.scenario import Scenario

SEEDS = range(80)
EPS = 0.2  # positions are rounded to 0.1 m


def _points(sc: Scenario) -> np.ndarray:
    return np.array([(0.0, 0.0)] + [(p.e_m, p.n_m) for p in sc.tp])


def _plan_view(sc: Scenario, obstacles: tuple = ()) -> object:
    """The obstacles (all standing from the ground to above 25 m) as the simulator's world."""
    return Scenario(tp=sc.tp, obstacle=obstacles or sc.obstacle).make_world()


def _at(xy: np.ndarray, alt: float = 25.0) -> np.ndarray:
    xy = np.atleast_2d(xy)
    return np.column_stack([xy, np.full(len(xy), alt)])


def test_same_seed_same_scenario_different_seeds_differ():
    a, la = generate(11)
    b, lb = generate(11)
    assert a == b and la == lb
    tours = {tuple((p.e_m, p.n_m) for p in generate(s)[0].tp) for s in range(20)}
    assert len(tours) == 20
    assert generate(11)[0].obstacle != generate(12)[0].obstacle


def test_layouts_keep_their_guarantees():
    """For many seeds: spacing, Home and TPs clear, takeoff run clear, TPs in the planned tour's order."""
    for seed in SEEDS:
        sc, layout = generate(seed)
        pts = _points(sc)
        n = len(sc.tp)
        assert 3 <= n <= 8 and layout["tps"] == n
        assert 1 <= len(layout["features"]) <= 3 and set(layout["kinds"]) <= set(KINDS)
        assert all(p.alt_m is None for p in sc.tp) and sc.mission.cruise_alt_m == CRUISE_ALT_M
        d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
        assert d[~np.eye(n + 1, dtype=bool)].min() >= MIN_SPACING_M, seed
        world = _plan_view(sc)
        assert world.clearance_many(_at(np.zeros(2)))[0] >= HOME_CLEAR_M, seed
        assert world.clearance_many(_at(pts[1:], CRUISE_ALT_M)).min() > 0.0, seed  # no TP inside an obstacle
        # Takeoff away from the first leg, its run clear of every obstacle.
        h = math.radians(sc.home.heading_deg)
        to_tp1 = math.atan2(pts[1][0], pts[1][1])
        assert math.cos(h - to_tp1) < -0.99, seed
        run = np.linspace(0.0, TAKEOFF_RUN_M, 126)[:, None] * [math.sin(h), math.cos(h)]
        assert world.clearance_many(_at(run)).min() > 0.0, seed
        # The file order is the planned tour (either way round: the daemon keeps the file's order).
        order = plan_tour(pts, closed=True)
        assert order in (list(range(n + 1)), [0, *range(n, 0, -1)]), seed
        assert 0.0 <= sc.wind.speed_m_s <= 6.0 and 0.0 <= sc.wind.turbulence_m_s <= 1.5
        assert sc.vehicle.cruise_m_s == 10.0 and sc.vehicle.bank_limit_deg == 45.0
        assert sc.lidar.max_range_m == 40.0 and sc.lidar.rate_hz == 500.0


def _leg(pts: np.ndarray, leg: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    a, b = pts[leg[0]], pts[leg[1]]
    length = float(np.hypot(*(b - a)))
    u = (b - a) / length
    return a, u, np.array([-u[1], u[0]]), length


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_stands_on_a_leg_of_the_planned_tour(kind):
    for seed in range(40):
        sc, layout = generate(seed, kinds=[kind])
        pts = _points(sc)
        n = len(sc.tp)
        order = plan_tour(pts, closed=True)
        planned_legs = {frozenset(p) for p in zip(order, order[1:] + order[:1], strict=True)}
        assert layout["kinds"] == [kind] * len(layout["features"])
        for f in layout["features"]:
            assert f["kind"] == kind and frozenset(f["leg"]) in planned_legs, (seed, f)
            a, u, left, length = _leg(pts, f["leg"])
            obs = [sc.obstacle[i] for i in f["obstacles"]]
            along = [float(np.dot([o.e_m, o.n_m] - a, u)) for o in obs]
            side = [float(np.dot([o.e_m, o.n_m] - a, left)) for o in obs]
            if kind == "tower":
                (o,) = obs
                assert o.kind == "cylinder" and 3.0 <= o.radius_m <= 12.0 and o.top_m >= 2 * CRUISE_ALT_M
                assert 0.3 * length - EPS <= along[0] <= 0.8 * length + EPS and abs(side[0]) <= 5.0 + EPS
            elif kind in ("wall", "low_building"):
                (o,) = obs
                assert o.kind == "box"
                across = (o.yaw_deg - math.degrees(math.atan2(*u))) % 180.0
                assert min(across, 180.0 - across) < 0.1, (seed, o)  # its width lies across the leg
                assert 0.3 * length - EPS <= along[0] <= 0.8 * length + EPS
                assert abs(side[0]) < o.size_e_m / 2  # the leg line goes through it
                if kind == "wall":
                    assert 60.0 <= o.size_e_m <= 160.0 and 4.0 <= o.size_n_m <= 10.0
                    assert o.top_m >= 2 * CRUISE_ALT_M
                else:
                    assert 40.0 <= o.size_e_m <= 120.0 and 3.0 - EPS <= o.top_m - CRUISE_ALT_M <= 8.0 + EPS
                world = _plan_view(sc, (o,))
                line = a + np.linspace(0.0, length, 400)[:, None] * u
                assert world.clearance_many(_at(line, CRUISE_ALT_M)).min() <= 0.0  # it blocks the leg at cruise
            elif kind == "cluster":
                assert 2 <= len(obs) <= 4 and all(o.kind == "cylinder" and o.top_m >= 100.0 for o in obs)
                assert along == sorted(along) and 0.25 * length - EPS <= along[0] and along[-1] <= 0.85 * length + EPS
                assert all(3.0 - EPS <= abs(s) <= 15.0 + EPS for s in side)
                assert all(s1 * s2 < 0 for s1, s2 in itertools.pairwise(side))  # staggered
            elif kind == "near_tp":
                (o,) = obs
                assert f["leg"][1] != 0 and 1.0 <= o.radius_m <= 3.0
                assert 25.0 - EPS <= length - along[0] <= 45.0 + EPS and abs(side[0]) <= 2.0 + EPS
            else:
                (o,) = obs
                assert f["leg"] == [n, 0] and 3.0 <= o.radius_m <= 12.0
                assert 60.0 - EPS <= length - along[0] <= 120.0 + EPS and abs(side[0]) <= 5.0 + EPS


def _bench(*args: str, timeout: float = 170.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pathguard", "bench", "avoid", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_bench_avoid_reports_consistent_json():
    """A short flight through the CLI: the keys and their consistency, not zero collisions (the suite's
    time budget; the aggregation over flights is the same code for one as for many)."""
    out = _bench("--flights", "1", "--seed", "7", "--max-tps", "3", "--keep-speedup", "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads(out.stdout)
    assert list(doc) == ["bench", "flights", "seed", "speedup", "collisions", "flights_with_collision", "clearance_m",
                         "tps_missed", "not_completed", "home_not_reached", "fast_forward_lagged", "flown_slower",
                         "failures", "by_kind", "wall_s", "median_flight_wall_s"]
    assert (doc["bench"], doc["flights"], doc["seed"], doc["speedup"]) == ("avoid", 1, 7, 25.0)
    assert isinstance(doc["collisions"], int) and doc["collisions"] >= doc["flights_with_collision"] >= 0
    assert doc["flights_with_collision"] <= doc["flights"] and doc["not_completed"] <= doc["flights"]
    assert 0 <= doc["home_not_reached"] <= doc["flights"] and doc["tps_missed"] >= 0
    assert doc["fast_forward_lagged"] in ([], [7])  # the flight's own loop_lag_ms.fast_forward_ok, by seed
    assert {} == doc["flown_slower"]  # --keep-speedup: flown once, at 25x
    c = doc["clearance_m"]
    assert set(c) == {"p1", "p50", "min"} and all(isinstance(v, float) for v in c.values())
    assert c["min"] <= c["p1"] <= c["p50"]
    assert len(doc["failures"]) <= doc["flights"] and doc["not_completed"] <= len(doc["failures"])
    for f in doc["failures"]:
        assert 7 == f["seed"] and f["reason"] in ("collision", "tps_missed", "timeout", "daemon_failed")
        assert set(f["kinds"]) <= set(KINDS) and f["tps_missed"] >= 0 and isinstance(f["completed"], bool)
        assert (f["reason"] == "collision") == (f["collisions"] > 0)
        assert (f["fast_forward_ok"] is False) == (7 in doc["fast_forward_lagged"]) and 25.0 == f["speedup"]
    assert sum(f["collisions"] for f in doc["failures"]) == doc["collisions"]
    assert sum(f["tps_missed"] for f in doc["failures"]) == doc["tps_missed"]
    expected_kinds = set(generate(7, max_tps=3)[1]["kinds"])
    assert set(doc["by_kind"]) == expected_kinds
    for row in doc["by_kind"].values():
        assert 1 == row["flights"] and 0 <= row["collisions"] <= doc["collisions"]
    assert sum(r["collisions"] for r in doc["by_kind"].values()) == doc["collisions"]
    assert doc["wall_s"] >= doc["median_flight_wall_s"] > 0


@pytest.mark.parametrize("budget_s, stands_at", [(math.inf, 50.0), (0.0, 25.0)])
async def test_a_flight_whose_loop_fell_behind_is_flown_again_slower_and_the_slower_flight_stands(
        monkeypatch, tmp_path, budget_s, stands_at):
    """The lag budget set so that every loop keeps up (inf) or none does (0): a flight that kept up is flown
    once; one that fell behind again at half the speedup, to the slowest allowed, and that flight is the
    one reported, lagging still, with the wall time of both."""
    from pathguard.bench import avoid
    from pathguard.configuration import Config
    from pathguard.service import sim_flight

    monkeypatch.setattr(sim_flight, "SIM_LAG_BUDGET_S", budget_s)
    scenario, layout = generate(7, max_tps=3)
    # 50x and 25x: what is tested is which flight stands, not how it flew
    r = await avoid.fly_honest(scenario, layout, speedup=50.0, config=Config(), out=tmp_path, slowest=25.0)
    assert stands_at == r.speedup and r.summary["loop_lag_ms"]["fast_forward_ok"] is (budget_s > 0)
    assert stands_at == json.loads((tmp_path / "summary.json").read_text())["speedup"]  # its record is kept
    doc = avoid.report([r], seed=7, speedup=50.0, wall_s=r.wall_s)
    assert ({} if budget_s else {"7": 25.0}) == doc["flown_slower"]
    assert ([] if budget_s else [7]) == doc["fast_forward_lagged"]
    assert all(stands_at == f["speedup"] for f in doc["failures"])


def test_bench_avoid_unknown_kind_is_a_usage_error():
    out = _bench("--kinds", "tower,nope", "--json", timeout=60)
    assert out.returncode == 2 and "nope" in out.stderr and out.stdout == ""
    out = _bench("--flights", "0", timeout=60)
    assert out.returncode == 2 and "--flights" in out.stderr
