"""The review pictures drawn from a record folder: route.png with its encounter zooms, timeline.png."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from pathguard.report.pictures import draw_pictures, route_figure
from pathguard.report.record import SECTORS, load_record
from pathguard.report.route_png import find_encounters, polygon_distance
from pathguard.report.timeline_png import PANELS, timeline_figure

OBSTACLE = (200.0, 33.0, 30.0)  # the track runs along n = 0: it passes 3 m from this circle's edge
DECISION_T = 7.0
SPEED = 20.0


def _write(folder: Path, name: str, rows: list[dict]) -> None:
    (folder / name).write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")


def _sample(t: float) -> dict:
    e = SPEED * t
    true = math.hypot(e - OBSTACLE[0], OBSTACLE[1]) - OBSTACLE[2]
    head = OBSTACLE[0] - 20.0 - e  # the head sector sees the obstacle come closer, then lose it
    left = true if true < 40 else None
    mode = "GUIDED" if 8.0 <= t < 14.0 else "AUTO"
    return {"type": "sample", "t": round(t, 3), "e": round(e, 2), "n": 0.0, "alt": 100.0, "airspeed": 21.0,
            "groundspeed": 20.0, "mode": mode,
            "ranges": {"head": round(head, 2) if 0 < head < 40 else None, "left": left, "right": None,
                       "up": None, "down": None},
            "blocked": {"head": bool(0 < head < 25), "left": bool(left is not None and left < 12), "right": False,
                        "up": False, "down": False},
            "block_m": {"head": 25.0, "left": 12.0, "right": 12.0, "up": 8.0, "down": 8.0},
            "clearance_m": round(true + 1.0, 2), "true_clearance_m": round(true, 2), "lidar_hz": 50.0, "link": True}


def _record(folder: Path, *, corrupt: bool = False) -> Path:
    summary = {"scenario": "pass", "mode": "sim", "completed": True, "tps_visited": ["TP1"], "tps_planned": 1,
               "reroutes": 1, "min_clearance_m": 3.0, "safety_radius_m": 10.0}
    (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    _write(folder, "events.jsonl", [
        {"t_s": 0.5, "sim_t_s": 5.0, "kind": "obstacle", "sector": "head", "range_m": 35.0},
        {"t_s": 0.7, "sim_t_s": DECISION_T, "kind": "decision", "case": 3, "decision": "left", "bits": "10000"},
        {"t_s": 0.8, "sim_t_s": 8.0, "kind": "reroute", "side": "left"},
        {"t_s": 1.4, "sim_t_s": 14.0, "kind": "sga_active"},
        {"t_s": 2.0, "sim_t_s": 20.0, "kind": "tp_reached", "tp": "TP1"},
    ])
    # Samples at 0.1 + 0.2 k s: no sample sits abeam the obstacle, so the 3 m must come from the track's line.
    rows = [{"type": "mission", "labels": ["TP1"], "tps": [[400.0, 0.0]]},
            {"type": "world", "circles": [list(OBSTACLE)], "polygons": []},
            {"type": "route", "t": 0.0, "source": "initial", "xy": [[400.0, 0.0], [0.0, 0.0]]},
            {"type": "map", "t": 6.0, "obstacles": [{"id": 1, "x_m": 201.0, "y_m": 35.0, "radius_m": 29.0,
                                                      "base_m": 0.0, "top_m": 60.0}]},
            {"type": "temporary", "t": 8.0, "xy": [200.0, -30.0]},
            {"type": "route", "t": 8.0, "source": "nn", "xy": [[200.0, -30.0], [400.0, 0.0], [0.0, 0.0]]}]
    rows += [_sample(0.1 + 0.2 * k) for k in range(100)]
    _write(folder, "timeline.jsonl", rows)
    if corrupt:
        with (folder / "timeline.jsonl").open("a", encoding="utf-8") as f:
            f.write('{"type": "sample", "t": 20.3, "e": 40\n')  # cut short by a power loss
            f.write(json.dumps(_sample(20.3)) + "\n")
    return folder


def _varied(pixels: np.ndarray) -> bool:
    """More than a blank region: several colours, a fair share of pixels not background white."""
    rgb = np.round(pixels[..., :3].reshape(-1, 3) * 255).astype(np.int64)
    colours = np.unique(rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2])
    return len(colours) > 5 and (rgb.min(axis=1) < 230).mean() > 0.01


def _image(path: Path) -> np.ndarray:
    assert path.exists()
    image = mpimg.imread(path)
    assert image.ndim == 3
    return image


def _encounter_distance(fig) -> list[float]:
    panels = [ax for ax in fig.axes if ax.get_title().startswith("encounter")]
    found = []
    for ax in panels:
        values = [float(m.group(1)) for t in ax.texts if (m := re.fullmatch(r"(-?\d+\.\d) m", t.get_text()))]
        assert 1 == len(values), [t.get_text() for t in ax.texts]
        assert f"{values[0]:.1f} m" in ax.get_title()
        found.append(values[0])
    return found


def test_both_pictures_are_written_with_content(tmp_path):
    """draw_pictures writes route.png (wider: it has an encounter) and timeline.png, atomically."""
    review = load_record(_record(tmp_path))
    assert [] == review.problems
    paths = draw_pictures(review, tmp_path / "out")
    assert {"route": tmp_path / "out" / "route.png", "timeline": tmp_path / "out" / "timeline.png"} == paths
    route, timeline = _image(paths["route"]), _image(paths["timeline"])
    assert 880 == route.shape[0] and route.shape[1] > 880 + 200  # the zoom column beside the 8 in map
    assert (1100, 1320) == timeline.shape[:2]
    width = route.shape[1]
    assert _varied(route[:, : width * 2 // 3]) and _varied(route[:, width * 3 // 4:])
    for band in np.array_split(timeline, 5, axis=0):
        assert _varied(band)
    assert ["route.png", "timeline.png"] == sorted(p.name for p in (tmp_path / "out").iterdir())  # no temp left


def test_pictures_default_to_the_record_folder(tmp_path):
    paths = draw_pictures(load_record(_record(tmp_path)))
    assert tmp_path / "route.png" == paths["route"] and paths["timeline"].parent == tmp_path
    assert paths["route"].stat().st_size > 0 and paths["timeline"].stat().st_size > 0


def test_route_has_an_encounter_zoom_with_the_distance_flown(tmp_path):
    """One zoom, on the true obstacle (the sensed one is drawn, not measured), labelled 3.0 m."""
    review = load_record(_record(tmp_path))
    fig = route_figure(review)
    assert [pytest.approx(3.0, abs=0.2)] == _encounter_distance(fig)
    main = next(ax for ax in fig.axes if ax.get_title().startswith("pass: completed"))
    assert "1/1 TPs" in main.get_title() and "1 reroutes" in main.get_title()
    # Beyond encounter_m the pass earns no zoom, and the figure is the plain square map.
    plain = route_figure(review, encounter_m=2.0)
    assert [] == _encounter_distance(plain)
    assert 1 == len(plain.axes) and (8.0, 8.0) == tuple(plain.get_size_inches())


def test_encounters_against_polygons_and_known_circles():
    """Polygon passes use the distance to the nearest edge (negative inside); known circles count only
    without true obstacles; the closest comes first and at most four are kept."""
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    d, edge = polygon_distance(np.array([[5.0, -3.0], [13.0, 14.0], [5.0, 2.0]]), square)
    assert [3.0, 5.0, -2.0] == pytest.approx(d.tolist())
    assert np.allclose([[5.0, 0.0], [10.0, 10.0], [5.0, 0.0]], edge)
    track = np.array([[-50.0, 14.0], [50.0, 14.0]])  # passes the square's corner (10, 10) 4 m above, between samples
    [enc] = find_encounters(track, polygons=[square])
    assert (4.0, "polygon") == (pytest.approx(enc.distance_m), enc.kind)
    assert (10.0, 10.0) == pytest.approx(enc.edge_xy)
    [cut] = find_encounters(np.array([[-50.0, 8.0], [50.0, 8.0]]), polygons=[square])
    assert 0.0 == cut.distance_m  # through the obstacle, no sample inside
    known = [(0.0, 20.0 + i, 5.0) for i in range(6)]
    assert [] == find_encounters(track, circles=[(0.0, 500.0, 5.0)], known=known)
    passes = find_encounters(track, known=known)
    assert [1.0, 2.0, 3.0, 4.0] == pytest.approx([e.distance_m for e in passes])
    assert ["known"] * 4 == [e.kind for e in passes]


def test_timeline_panels_lines_and_markers(tmp_path):
    review = load_record(_record(tmp_path))
    fig = timeline_figure(review, safety_m=10.0)
    by_title = {ax.get_title(): ax for ax in fig.axes if ax.get_title()}
    assert list(PANELS) == list(by_title)
    ranges = by_title["sector ranges"]
    labels = [line.get_label() for line in ranges.get_lines()]
    assert list(SECTORS) == [lb for lb in labels if lb in SECTORS]
    assert 1 == labels.count("head block threshold")
    threshold = ranges.get_lines()[labels.index("head block threshold")]
    assert np.allclose(threshold.get_ydata(), 25.0)
    head = ranges.get_lines()[labels.index("head")].get_ydata()
    assert np.isnan(head).any() and np.isfinite(head).any()  # gaps where there was no return
    for ax in by_title.values():
        decisions = [line for line in ax.get_lines() if line.get_gid() == "marker:decision"]
        assert 1 == len(decisions)
        assert [DECISION_T, DECISION_T] == pytest.approx(list(decisions[0].get_xdata()))
        assert any(line.get_gid() == "marker:reroute" for line in ax.get_lines())
    assert "case 3 left" in [t.get_text() for t in ranges.texts]
    mode = by_title["mode"]
    assert {"AUTO", "GUIDED"} <= {t.get_text() for t in mode.texts}
    assert 3 == len(mode.patches)  # AUTO, GUIDED, AUTO
    assert any(line.get_gid() == "marker:tp_reached" for line in mode.get_lines())
    legend_texts = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert {"decision", "reroute", "sga_active (replan)", "tp reached"} <= set(legend_texts)
    clearance = by_title["clearance"]
    assert {"to nearest known obstacle", "to nearest true obstacle", "safety radius 10 m"} <= {
        line.get_label() for line in clearance.get_lines()}
    blocked = by_title["blocked"]
    assert 2 == sum(1 for c in blocked.collections if len(c.get_paths()))  # head and left were blocked
    assert "altitude (m)" == by_title["altitude / airspeed"].get_ylabel()
    assert any(ax.get_ylabel() == "airspeed (m/s)" for ax in fig.axes)


def test_summary_only_record_still_draws_both(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": "empty", "completed": False}), encoding="utf-8")
    review = load_record(tmp_path)
    assert 0 == len(review.samples)
    paths = draw_pictures(review)
    assert (880, 880) == _image(paths["route"]).shape[:2]
    assert (1100, 1320) == _image(paths["timeline"]).shape[:2]
    assert "empty: NOT completed" == route_figure(review).axes[0].get_title()


def test_corrupt_timeline_line_is_named_and_the_rest_drawn(tmp_path):
    review = load_record(_record(tmp_path, corrupt=True))
    assert 101 == len(review.samples)  # the line after the damaged one is read
    assert 1 == len(review.problems) and re.search(r"timeline\.jsonl:107: not JSON", review.problems[0])
    paths = draw_pictures(review)
    assert _varied(_image(paths["timeline"])) and _varied(_image(paths["route"]))
    assert "1 problem(s)" in timeline_figure(review)._suptitle.get_text()
