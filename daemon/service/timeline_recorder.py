"""``timeline.jsonl``: the flight sampled for its review (format in ``report/record.py``).

Five times a second of flight time: where the aircraft is, its mode and speeds, the five sector
ranges with their blocked bits and block distances, and the clearance to the nearest known obstacle;
and, as they change, the route in force, temporary TPs and the obstacle map. Written by a thread
(``WriterThread``): a slow card never holds the loop, a failed write is counted, never raised.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pathguard.logs import get_logger
from pathguard.writer_thread import JsonLinesFile

log = get_logger("timeline")

SAMPLE_PERIOD_S = 0.2  # of flight time: 4.4 m at 22 m/s, fine enough to see a pass by an obstacle
MAP_PERIOD_S = 1.0  # the obstacle map is written at most this often (it changes on every merged hit)

Pose = Callable[[], "tuple[float, float, float] | None"]


def _r(value: Any, digits: int = 2) -> float | None:
    if value is None:
        return None
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


class TimelineRecorder:
    """Samples a ``Daemon`` into ``path`` while ``run(daemon)`` runs.

    ``pose`` gives the position to record (default: the daemon's telemetry); ``true_clearance``,
    for simulated flights, the distance from a position to the nearest true obstacle."""

    def __init__(self, path: str | Path, *, pose: Pose | None = None,
                 true_clearance: Callable[[float, float, float], float] | None = None,
                 period_s: float = SAMPLE_PERIOD_S) -> None:
        self.path = Path(path)
        self.pose = pose
        self.true_clearance = true_clearance
        self.period_s = period_s
        self._lines = JsonLinesFile(self.path, name="timeline", on_error=self._failed, compact=True)
        self._plan_id: int | None = None
        self._temporary = 0
        self._map_key: tuple | None = None
        self._map_t = -math.inf
        self._mission_written = False
        self.samples = 0

    def write(self, row: dict[str, Any]) -> None:
        self._lines.write(row)

    def write_world(self, circles: list[tuple[float, float, float]], polygons: list[np.ndarray]) -> None:
        """The true obstacles of a simulated flight, drawn in its review."""
        self.write({"type": "world", "circles": [[round(float(v), 2) for v in c] for c in circles],
                    "polygons": [np.round(np.asarray(p, dtype=float), 2).tolist() for p in polygons]})

    def _failed(self, exc: BaseException) -> None:
        log.error("timeline_write_failed", path=str(self.path), error=f"{type(exc).__name__}: {exc}")

    async def run(self, daemon: Any) -> None:
        try:
            while True:
                await asyncio.sleep(self.period_s / max(daemon.speedup, 1e-6))
                with contextlib.suppress(Exception):  # the record must never stop the flight
                    self.sample(daemon)
        finally:
            with contextlib.suppress(Exception):
                self._write_map(daemon, force=True)

    def sample(self, daemon: Any) -> None:
        d, vehicle, reader = daemon.decision, daemon.vehicle, daemon.reader
        if d is None or vehicle is None or reader is None:
            return
        t = daemon.events.now()
        if not self._mission_written:
            self._mission_written = True
            self.write({"type": "mission", "labels": list(d.labels),
                        "tps": np.round(np.asarray(d.tps_xy, dtype=float), 2).tolist()})
        plan = d.plan
        if plan is not None and id(plan) != self._plan_id:
            self._plan_id = id(plan)
            self.write({"type": "route", "t": _r(t, 3), "source": plan.source,
                        "xy": np.round(plan.route_xy(), 2).tolist()})
        for xy in d.temporary_xy[self._temporary:]:
            self.write({"type": "temporary", "t": _r(t, 3), "xy": [_r(xy[0]), _r(xy[1])]})
        self._temporary = len(d.temporary_xy)
        if t - self._map_t >= MAP_PERIOD_S:
            self._write_map(daemon)
        s = vehicle.state
        pose = self.pose() if self.pose is not None else (s.e_m, s.n_m, s.alt_rel_m)
        if pose is None or not all(math.isfinite(v) for v in pose):
            return
        e, n, alt = pose
        sweep = reader.sweep
        row = {"type": "sample", "t": _r(t, 3), "e": _r(e), "n": _r(n), "alt": _r(alt),
               "airspeed": _r(s.airspeed_m_s), "groundspeed": _r(s.groundspeed_m_s), "mode": s.mode,
               "ranges": {name: _r(sec.range_m) for name, sec in sweep.sectors.items()},
               "blocked": {name: bool(sec.blocked) for name, sec in sweep.sectors.items()},
               "block_m": {name: _r(reader.threshold_m(name)) for name in sweep.sectors},
               "clearance_m": _r(self._known_clearance(d, e, n)),
               "lidar_hz": _r(sweep.health.readings_per_s, 1), "link": bool(s.link_ok)}
        if self.true_clearance is not None:
            row["true_clearance_m"] = _r(self.true_clearance(e, n, alt))
        self.write(row)
        self.samples += 1

    @staticmethod
    def _known_clearance(d: Any, e: float, n: float) -> float | None:
        obstacles = d.obstacles.obstacles
        if not obstacles:
            return None
        xyr = np.array([(o.x_m, o.y_m, o.radius_m) for o in obstacles], dtype=float)
        return float(np.min(np.hypot(xyr[:, 0] - e, xyr[:, 1] - n) - xyr[:, 2]))

    def _write_map(self, daemon: Any, *, force: bool = False) -> None:
        d = daemon.decision
        if d is None:
            return
        obstacles = [o.as_dict() for o in d.obstacles.obstacles]
        key = tuple((o["id"], o["x_m"], o["y_m"], o["radius_m"], o["base_m"], o["top_m"]) for o in obstacles)
        if key == self._map_key and not force:
            return
        if key != self._map_key:
            self.write({"type": "map", "t": _r(daemon.events.now(), 3), "obstacles": obstacles})
        self._map_key = key
        self._map_t = daemon.events.now()

    def flush(self) -> None:
        self._lines.flush()

    def close(self) -> None:
        self._lines.close()
