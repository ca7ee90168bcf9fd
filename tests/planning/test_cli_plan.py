"""`pathguard plan` and `pathguard bench plan` on the command line."""

from __future__ import annotations

import json

from pathguard.cli import main


def test_plan_all_writes_files_and_json(repo, tmp_path, capsys):
    """`plan --algorithm all --json` reports all three algorithms and writes the picture and missions."""
    mission = repo / "config" / "missions" / "figure6.plan"
    code = main(["plan", str(mission), "--algorithm", "all", "--seed", "1", "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert 0 == code
    assert ["nn", "random", "sga"] == sorted(out["algorithms"])
    for result in out["algorithms"].values():
        assert {"length_m", "ms", "order"} <= set(result)
        assert 0 == result["order"][0]
        assert list(range(out["tps"] + 1)) == sorted(result["order"])
    assert out["algorithms"]["sga"]["length_m"] <= out["algorithms"]["nn"]["length_m"]
    for name in ("route.png", "mission.plan", "mission.waypoints"):
        assert (tmp_path / name).stat().st_size > 0


def test_planned_mission_reads_back_in_the_planned_order(repo, tmp_path, capsys):
    """The written .waypoints holds the TPs in the SGA's order."""
    from pathguard.missions.files import load_mission

    source = repo / "config" / "missions" / "grid20.waypoints"
    assert 0 == main(["plan", str(source), "--seed", "2", "--deadline-ms", "500", "--out", str(tmp_path), "--json"])
    order = json.loads(capsys.readouterr().out)["algorithms"]["sga"]["order"]
    original = load_mission(source)
    planned = load_mission(tmp_path / "mission.waypoints")
    expected = [(round(original.tps[i - 1].lat_deg, 7), round(original.tps[i - 1].lon_deg, 7)) for i in order[1:]]
    assert expected == [(round(tp.lat_deg, 7), round(tp.lon_deg, 7)) for tp in planned.tps]


def test_bad_mission_file_exits_2(tmp_path, capsys):
    """A file that is no mission exits with code 2 and names the file."""
    bad = tmp_path / "broken.plan"
    bad.write_text("{ not json", encoding="utf-8")
    assert 2 == main(["plan", str(bad), "--out", str(tmp_path / "out")])
    assert "broken.plan" in capsys.readouterr().err


def test_bench_plan_quick(capsys):
    """`bench plan --quick --json` reports a summary with every method and the GA-vs-seed figures."""
    assert 0 == main(["bench", "plan", "--quick", "--json", "--no-references"])
    report = json.loads(capsys.readouterr().out)
    methods = {row["method"] for row in report["summary"]}
    assert {"random", "nn", "sga_paper", "sga_default"} <= methods
    assert {"instances", "beats_seed_fraction"} <= set(report["ga_vs_seed"])
    assert 1.0 == report["targets"]["n12_optimal_fraction"]
    # The fixed-wing section: a tour over 25 points of a 1 km square flown with turns of ~50 m is longer
    # than its polyline (the loops a wing flies where the next point lies inside its turn).
    (row,) = report["fixed_wing"]
    assert (25, 22.0) == (row["n"], row["airspeed_m_s"]) and 45.0 < row["turn_radius_m"] < 60.0
    assert row["flown_m"] > row["euclidean_m"] and row["flown_over_euclidean"] > 1.0
    # improved for its flight, the tour never flies longer than the polyline's tour did
    assert row["flown_search_m"] <= row["flown_m"] and row["flown_search_gain_pct"] >= 0.0
    assert 0 <= row["flown_search_passed"] <= row["n"] and 0 <= row["passed"] <= row["n"]
    # its TPs at a radius no narrower than the mission's, leaving no more of them off the track than the first
    assert 15.0 <= row["flown_search_accept_m"] <= 30.0 and 0 <= row["flown_search_outside"] <= row["outside"]
    # the Dubins anchor: paths of the turn radius through every point are longer than the polyline, and
    # ArduPlane's guidance flies its order longer than the polyline too
    assert row["euclidean_m"] < min(row["dubins_m"], row["dubins_order_flown_m"])
