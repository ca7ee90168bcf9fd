"""A flight record read back from its folder: what `pathguard review` and the pictures are drawn from.

A record (``pathguard sim --out DIR`` or a ``pathguard run`` record under the state directory) holds
``summary.json``, ``events.jsonl``, ``timeline.jsonl`` and ``flight.tlog``. ``timeline.jsonl`` is
written by the daemon as it flies (``service/timeline_recorder.py``), one JSON object a line, each
with a ``type``:

* ``mission``: ``labels``, ``tps`` ([[e, n], ...], local ENU metres around Home)
* ``world``: the scenario's true obstacles (simulated flights only): ``circles`` [[e, n, r], ...]
  and ``polygons`` [[[e, n], ...], ...]
* ``route``: a route made active, ``t``, ``source`` (initial, nn, sga, resumed, ...), ``xy``
* ``temporary``: a temporary TP, ``t``, ``xy`` [e, n]
* ``map``: the obstacle map after a change, ``t``, ``obstacles`` [{x_m, y_m, radius_m, base_m, top_m}]
* ``sample``: ``t``, ``e``, ``n``, ``alt``, ``airspeed``, ``groundspeed``, ``mode`` (by name),
  ``ranges`` {sector: metres or null}, ``blocked`` {sector: bool}, ``block_m`` {sector: metres},
  ``clearance_m`` (to the nearest known obstacle's edge, null with none known), ``true_clearance_m``
  (simulated flights: to the nearest true obstacle), ``lidar_hz``, ``link`` (bool)

``t`` is the events' clock: their ``sim_t_s`` where they have one, else ``t_s``. A line that does
not parse is skipped and named (file, line, what was wrong) in ``problems``: a record cut short by a
power loss is still read.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pathguard.errors import InputError

SUMMARY, EVENTS, TIMELINE, TLOG = "summary.json", "events.jsonl", "timeline.jsonl", "flight.tlog"
SECTORS = ("head", "left", "right", "up", "down")
MARKER_KINDS = ("obstacle", "decision", "reroute", "climb", "nn_active", "sga_active", "failsafe",
                "failsafe_cleared", "stand_down", "upload_retry", "upload_failed_loiter", "reroute_failed",
                "collision", "tp_reached")


@dataclass
class Samples:
    """The sampled flight as arrays of equal length (NaN where a value was missing)."""

    t: np.ndarray
    e: np.ndarray
    n: np.ndarray
    alt: np.ndarray
    airspeed: np.ndarray
    groundspeed: np.ndarray
    mode: list[str]
    ranges: dict[str, np.ndarray]  # NaN: no return (clear)
    blocked: dict[str, np.ndarray]  # bool
    block_m: dict[str, np.ndarray]
    clearance_m: np.ndarray  # to the nearest known obstacle's edge; NaN with none known
    true_clearance_m: np.ndarray  # NaN where not known (a real flight)

    def __len__(self) -> int:
        return len(self.t)

    def mode_spans(self) -> list[tuple[float, float, str]]:
        """(start, end, mode) of each stretch flown in one mode."""
        spans: list[tuple[float, float, str]] = []
        for i, mode in enumerate(self.mode):
            t = float(self.t[i])
            if spans and spans[-1][2] == mode:
                spans[-1] = (spans[-1][0], t, mode)
            else:
                if spans:
                    spans[-1] = (spans[-1][0], t, spans[-1][2])
                spans.append((t, t, mode))
        return spans


@dataclass
class FlightReview:
    """Everything a record says, ready to draw or to summarise."""

    folder: Path
    summary: dict[str, Any]
    events: list[dict[str, Any]]
    labels: list[str]
    tps_xy: np.ndarray  # (n, 2)
    world_circles: list[tuple[float, float, float]]
    world_polygons: list[np.ndarray]
    routes: list[dict[str, Any]]  # {"t", "source", "xy": (k, 2) array}
    temporary_xy: np.ndarray  # (k, 2)
    known_obstacles: list[dict[str, float]]  # the map as last written
    samples: Samples
    problems: list[str] = field(default_factory=list)

    @property
    def kind(self) -> str:
        """"sim" or "run"."""
        return "run" if self.summary.get("mode") == "run" else "sim"

    @property
    def name(self) -> str:
        return str(self.summary.get("scenario") or self.summary.get("config") or self.folder.name)

    def event_time(self, event: dict[str, Any]) -> float:
        t = _num(event.get("sim_t_s"))
        return t if math.isfinite(t) else _num(event.get("t_s"))

    def markers(self) -> list[tuple[float, str, dict[str, Any]]]:
        """(t, kind, event) of the events worth a marker on the timeline."""
        return [(self.event_time(e), e["kind"], e) for e in self.events if e.get("kind") in MARKER_KINDS]


def _read_jsonl(path: Path, problems: list[str]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    if not path.exists():
        problems.append(f"{path}: missing")
        return rows
    with path.open(encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                problems.append(f"{path}:{number}: not JSON ({exc.msg} at column {exc.colno})")
                continue
            if not isinstance(row, dict):
                problems.append(f"{path}:{number}: expected a JSON object, found {type(row).__name__}")
                continue
            rows.append(row)
    return rows


def _num(value: Any) -> float:
    try:
        return math.nan if value is None else float(value)
    except (TypeError, ValueError):
        return math.nan


def _xy(value: Any, where: str, problems: list[str]) -> np.ndarray:
    try:
        xy = np.asarray(value, dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        problems.append(f"{where}: expected [[e, n], ...]")
        return np.zeros((0, 2))
    return xy


def _samples(rows: list[dict[str, Any]]) -> Samples:
    def col(key: str) -> np.ndarray:
        return np.array([_num(r.get(key)) for r in rows], dtype=float)

    def per_sector(key: str, default: Any, convert) -> dict[str, np.ndarray]:
        out = {}
        for name in SECTORS:
            values = [(r.get(key) or {}).get(name, default) if isinstance(r.get(key), dict) else default
                      for r in rows]
            out[name] = np.array([convert(v) for v in values])
        return out

    return Samples(t=col("t"), e=col("e"), n=col("n"), alt=col("alt"), airspeed=col("airspeed"),
                   groundspeed=col("groundspeed"), mode=[str(r.get("mode", "?")) for r in rows],
                   ranges=per_sector("ranges", None, _num), blocked=per_sector("blocked", False, bool),
                   block_m=per_sector("block_m", None, _num), clearance_m=col("clearance_m"),
                   true_clearance_m=col("true_clearance_m"))


def load_record(folder: str | Path) -> FlightReview:
    """Read a record folder; InputError when it holds no record at all (no summary and no timeline)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(str(folder), "", "expected a flight record folder (summary.json, events.jsonl, "
                         "timeline.jsonl)")
    problems: list[str] = []
    summary: dict[str, Any] = {}
    summary_path = folder / SUMMARY
    if summary_path.exists():
        try:
            loaded = json.loads(summary_path.read_text(encoding="utf-8", errors="replace"))
            summary = loaded if isinstance(loaded, dict) else {}
            if not isinstance(loaded, dict):
                problems.append(f"{summary_path}: expected a JSON object")
        except json.JSONDecodeError as exc:
            problems.append(f"{summary_path}:{exc.lineno}: not JSON ({exc.msg})")
    timeline_path = folder / TIMELINE
    if not summary_path.exists() and not timeline_path.exists():
        raise InputError(str(folder), "", "no summary.json or timeline.jsonl: not a flight record folder")
    events = _read_jsonl(folder / EVENTS, problems)
    rows = _read_jsonl(timeline_path, problems)
    labels: list[str] = []
    tps = np.zeros((0, 2))
    circles: list[tuple[float, float, float]] = []
    polygons: list[np.ndarray] = []
    routes: list[dict[str, Any]] = []
    temporary: list[tuple[float, float]] = []
    known: list[dict[str, float]] = []
    sample_rows: list[dict[str, Any]] = []
    for number, row in enumerate(rows, 1):
        where = f"{timeline_path}: {row.get('type')!r} line {number}"
        try:
            match row.get("type"):
                case "sample":
                    sample_rows.append(row)
                case "mission":
                    labels = [str(x) for x in row.get("labels", [])]
                    tps = _xy(row.get("tps", []), where, problems)
                case "world":
                    circles = [tuple(map(float, c[:3])) for c in row.get("circles", []) if len(c) >= 3]
                    polygons = [_xy(p, where, problems) for p in row.get("polygons", [])]
                case "route":
                    routes.append({"t": _num(row.get("t")), "source": str(row.get("source", "?")),
                                   "xy": _xy(row.get("xy", []), where, problems)})
                case "temporary":
                    xy = _xy(row.get("xy", []), where, problems)
                    temporary.extend(map(tuple, xy))
                case "map":
                    known = [o for o in row.get("obstacles", []) if isinstance(o, dict)]
                case other:
                    problems.append(f"{where}: unknown type {other!r}")
        except (TypeError, ValueError, AttributeError, IndexError) as exc:  # JSON, but not the shape expected
            problems.append(f"{where}: unexpected shape ({type(exc).__name__}: {exc})")
    sample_rows = [r for r in sample_rows if math.isfinite(_num(r.get("t")))]
    sample_rows.sort(key=lambda r: _num(r.get("t")))
    return FlightReview(folder=folder, summary=summary, events=events, labels=labels, tps_xy=tps,
                        world_circles=circles, world_polygons=polygons, routes=routes,
                        temporary_xy=np.array(temporary, dtype=float).reshape(-1, 2), known_obstacles=known,
                        samples=_samples(sample_rows), problems=problems)
