"""`pathguard bench avoid`: a randomized avoidance benchmark on the built-in simulator.

Each flight's mission and obstacle layout is generated from a seed (flight i: seed S + i), flown by
the unchanged daemon, and measured: collisions, clearance, missed TPs, failures. It measures and
does not gate: the exit code is 0 whenever the bench ran. ``generate`` is pure (no flying), so the
layouts can be checked on their own.

Obstacles are put on legs of the tour the daemon will plan: the TPs are planned with the daemon's
own algorithm (SGA) and written in that order, so the daemon flies them in file order (it keeps
the file's order of two equally long tours) and meets each obstacle on the leg it was put on,
until a reroute changes the order.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import itertools
import json
import math
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pathguard.commands import common
from pathguard.sim.scenario import (
    HomeSpec,
    LidarSpec,
    MissionSpec,
    ObstacleSpec,
    Point,
    Scenario,
    VehicleSpec,
    WindSpec,
)

HELP = "randomized avoidance benchmark: seeded missions and obstacles flown in the simulator"

KINDS = ("tower", "wall", "low_building", "cluster", "near_tp", "near_home")
SPEEDUP = 25.0
CRUISE_ALT_M = 50.0
AREA_M = 400.0  # TPs lie within +-AREA_M east and north of Home
MIN_SPACING_M = 120.0  # between TPs and from Home: legs long enough to see, turn and avoid
MIN_TPS, MAX_TPS = 3, 8
HOME_CLEAR_M = 20.0  # no obstacle this close to Home (plan view)
TP_CLEAR_M = 15.0  # a TP counts as visited within the acceptance radius: keep that much of it clear
TAKEOFF_RUN_M = 250.0  # NAV_TAKEOFF runs straight on along the heading at full throttle
TAKEOFF_CLEAR_M = 30.0  # lateral margin of the takeoff run
PLACE_TRIES = 60
MISSION_TRIES = 200
TALL_TOP_M = (100.0, 200.0)  # "far above cruise": no climb gets over it
PLAN_VIEW_ALT_M = 25.0  # every obstacle spans 0..top > 50 m: clearance at 25 m is the plan-view distance


@dataclass(frozen=True)
class Feature:
    """One obstacle feature of a layout: its kind, the leg it was put on and the obstacles it made."""

    kind: str
    leg: tuple[int, int]  # point indices, 0 = Home, i = TP i (TPs are in tour order)
    obstacles: tuple[ObstacleSpec, ...]
    along_m: float  # distance along the leg from its start to the (first) obstacle's centre

    def describe(self, first_index: int) -> dict[str, Any]:
        return {"kind": self.kind, "leg": list(self.leg), "along_m": round(self.along_m, 1),
                "obstacles": list(range(first_index, first_index + len(self.obstacles))),
                "centres_m": [[o.e_m, o.n_m] for o in self.obstacles]}


# ---------------------------------------------------------------------------------------------- generator
def _r(x: float, nd: int = 1) -> float:
    """Rounded for readable scenario files; every check runs on the rounded values."""
    return round(float(x), nd)


def _tps(rng: np.random.Generator, n: int) -> np.ndarray | None:
    pts: list[np.ndarray] = [np.zeros(2)]  # Home first: the spacing holds from Home too
    for _ in range(n):
        for _ in range(500):
            p = np.round(rng.uniform(-AREA_M, AREA_M, 2), 1)
            if min(float(np.hypot(*(p - q))) for q in pts) >= MIN_SPACING_M:
                pts.append(p)
                break
        else:
            return None
    return np.array(pts[1:])


def planned_order(points: np.ndarray) -> list[int]:
    """The closed tour from Home (row 0) the daemon plans at start-up (SGA, as the default config)."""
    from pathguard.planning import plan_tour

    return plan_tour(points, start=0, closed=True, algorithm="sga", seed=0)


def bearing_deg(de: float, dn: float) -> float:
    return math.degrees(math.atan2(de, dn)) % 360.0


def _tall(rng: np.random.Generator) -> float:
    return _r(rng.uniform(*TALL_TOP_M))


def _cyl(e: float, n: float, r: float, top: float, name: str) -> ObstacleSpec:
    return ObstacleSpec(kind="cylinder", e_m=_r(e), n_m=_r(n), radius_m=_r(r), base_m=0.0, top_m=top, name=name)


def _box(e: float, n: float, width: float, depth: float, top: float, yaw: float, name: str) -> ObstacleSpec:
    # yaw = the leg's bearing turns the box's north axis along the leg: size_e_m lies across it.
    return ObstacleSpec(kind="box", e_m=_r(e), n_m=_r(n), size_e_m=_r(width), size_n_m=_r(depth), base_m=0.0,
                        top_m=top, yaw_deg=_r(yaw % 360.0), name=name)


class _Layout:
    """The geometry a feature is placed in: points (Home + TPs in tour order), legs, takeoff run."""

    def __init__(self, points: np.ndarray, heading_deg: float) -> None:
        self.points = points
        n = len(points)
        self.legs = [(i, (i + 1) % n) for i in range(n)]
        h = math.radians(heading_deg)
        steps = np.linspace(0.0, TAKEOFF_RUN_M, int(TAKEOFF_RUN_M / 2) + 1)
        self.takeoff = np.column_stack([steps * math.sin(h), steps * math.cos(h), np.full_like(steps, PLAN_VIEW_ALT_M)])

    def leg_frame(self, leg: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Start, unit direction, unit left normal and length of a leg."""
        a, b = self.points[leg[0]], self.points[leg[1]]
        length = float(np.hypot(*(b - a)))
        u = (b - a) / length
        return a, u, np.array([-u[1], u[0]]), length

    def fits(self, obstacles: Sequence[ObstacleSpec]) -> bool:
        """Clear of Home, of every TP and of the takeoff run."""
        world = Scenario(tp=(Point(e_m=0.0, n_m=0.0),), obstacle=tuple(obstacles)).make_world()
        home = world.clearance_many(np.array([[0.0, 0.0, PLAN_VIEW_ALT_M]]))[0]
        tps = np.column_stack([self.points[1:], np.full(len(self.points) - 1, PLAN_VIEW_ALT_M)])
        return bool(home >= HOME_CLEAR_M and world.clearance_many(tps).min() >= TP_CLEAR_M
                    and world.clearance_many(self.takeoff).min() >= TAKEOFF_CLEAR_M)


def _place(kind: str, rng: np.random.Generator, lay: _Layout, used_legs: set[tuple[int, int]],
           label: str) -> Feature | None:
    """One feature of ``kind`` on a leg (an unused one when there is one), resampled until it fits."""
    last = len(lay.points) - 1
    if kind == "near_home":
        legs = [(last, 0)]
    elif kind == "near_tp":
        legs = [leg for leg in lay.legs if leg[1] != 0]
    else:
        legs = [leg for leg in lay.legs if lay.leg_frame(leg)[3] >= 150.0] or list(lay.legs)
    fresh = [leg for leg in legs if leg not in used_legs]
    legs = fresh or legs
    for _ in range(PLACE_TRIES):
        leg = legs[int(rng.integers(len(legs)))]
        a, u, left, length = lay.leg_frame(leg)
        yaw = bearing_deg(*u)
        obs: list[ObstacleSpec]
        if kind == "tower":
            along = rng.uniform(0.3, 0.8) * length
            c = a + along * u + rng.uniform(-5.0, 5.0) * left
            obs = [_cyl(*c, rng.uniform(3.0, 12.0), _tall(rng), label)]
        elif kind in ("wall", "low_building"):
            along = rng.uniform(0.3, 0.8) * length
            if kind == "wall":
                width, depth, top = rng.uniform(60.0, 160.0), rng.uniform(4.0, 10.0), _tall(rng)
            else:
                width, depth, top = rng.uniform(40.0, 120.0), rng.uniform(10.0, 40.0), \
                    _r(CRUISE_ALT_M + rng.uniform(3.0, 8.0))
            c = a + along * u + rng.uniform(-0.2, 0.2) * width * left  # off-centre, still across the leg
            obs = [_box(*c, width, depth, top, yaw, label)]
        elif kind == "cluster":
            k = int(rng.integers(2, 5))
            # One bin of 25-85 % of the leg per tower, so they stand in file; alternate sides: staggered.
            bins = np.linspace(0.25, 0.85, k + 1)
            fracs = [rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo)) for lo, hi in itertools.pairwise(bins)]
            side = 1.0 if rng.random() < 0.5 else -1.0
            obs = []
            for j, f in enumerate(fracs):
                c = a + f * length * u + side * (-1.0) ** j * rng.uniform(3.0, 15.0) * left
                obs.append(_cyl(*c, rng.uniform(3.0, 8.0), _tall(rng), f"{label}.{j + 1}"))
            along = fracs[0] * length
        elif kind == "near_tp":
            along = length - rng.uniform(25.0, 45.0)
            c = a + along * u + rng.uniform(-2.0, 2.0) * left
            obs = [_cyl(*c, rng.uniform(1.0, 3.0), _tall(rng), label)]
        elif kind == "near_home":
            # The last leg ends at Home: measured back from it.
            along = length - rng.uniform(60.0, 120.0)
            c = a + along * u + rng.uniform(-5.0, 5.0) * left
            obs = [_cyl(*c, rng.uniform(3.0, 12.0), _tall(rng), label)]
        else:
            raise ValueError(f"unknown obstacle kind {kind!r}")
        if lay.fits(obs):
            return Feature(kind, leg, tuple(obs), float(along))
    return None


def _features(rng: np.random.Generator, tps: np.ndarray, chosen: Sequence[str]
              ) -> tuple[np.ndarray, float, list[Feature]] | None:
    """Home + the TPs in planned tour order, the takeoff heading, and the features (None: one did not fit)."""
    order = planned_order(np.vstack([np.zeros(2), tps]))
    points = np.vstack([np.zeros(2), tps[[i - 1 for i in order[1:]]]])
    # Take off away from the first leg and turn back over Home, as the shipped scenarios do.
    heading = _r(bearing_deg(*(-points[1])))
    lay = _Layout(points, heading)
    features: list[Feature] = []
    for j, kind in enumerate(chosen):
        f = _place(kind, rng, lay, {g.leg for g in features}, f"{kind} {j + 1}")
        if f is None:
            return None
        features.append(f)
    return points, heading, features


def scenario_toml(scenario: Scenario) -> str:
    """The scenario as a file `pathguard sim` can fly again."""
    from pathguard import schema

    return schema.to_toml(scenario)


def validated(scenario: Scenario) -> Scenario:
    """Validated exactly as a scenario file is: rendered to TOML and loaded back (ScenarioError if bad)."""
    from pathguard import schema
    from pathguard.errors import ScenarioError

    loaded = schema.load(Scenario, tomllib.loads(scenario_toml(scenario)), scenario.source, ScenarioError)
    return replace(loaded, source=scenario.source)


def generate(seed: int, *, kinds: Sequence[str] | None = None, max_tps: int = MAX_TPS,
             vehicle: VehicleSpec | None = None, lidar: LidarSpec | None = None) -> tuple[Scenario, dict[str, Any]]:
    """The scenario of flight ``seed`` and its layout (kinds, legs, obstacle positions); deterministic."""
    kinds = tuple(kinds) if kinds else KINDS
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown obstacle kind(s) {unknown}, expected some of {list(KINDS)}")
    if not MIN_TPS <= max_tps <= MAX_TPS:
        raise ValueError(f"max_tps must be in {MIN_TPS}..{MAX_TPS}, found {max_tps!r}")
    rng = np.random.default_rng(seed)
    n_tps = int(rng.integers(MIN_TPS, max_tps + 1))
    chosen = [str(k) for k in rng.choice(kinds, size=int(rng.integers(1, 4)))]
    wind = WindSpec(speed_m_s=_r(rng.uniform(0.0, 6.0)), from_deg=_r(rng.uniform(0.0, 360.0)),
                    turbulence_m_s=_r(rng.uniform(0.0, 1.5), 2))
    for _ in range(MISSION_TRIES):  # a mission none of whose legs fits a feature is drawn again
        tps = _tps(rng, n_tps)
        drawn = None if tps is None else _features(rng, tps, chosen)
        if drawn is not None:
            break
    else:
        raise RuntimeError(f"seed {seed}: no layout of {chosen} fits after {MISSION_TRIES} missions")
    points, heading, features = drawn
    obstacles = tuple(o for f in features for o in f.obstacles)
    scenario = Scenario(
        name=f"avoid-{seed}", description=f"bench avoid, seed {seed}: {', '.join(chosen)}",
        home=replace(HomeSpec(), heading_deg=heading), mission=MissionSpec(cruise_alt_m=CRUISE_ALT_M),
        tp=tuple(Point(e_m=float(e), n_m=float(n), name=f"TP{i + 1}") for i, (e, n) in enumerate(points[1:])),
        obstacle=obstacles, vehicle=vehicle or VehicleSpec(), lidar=lidar or LidarSpec(), wind=wind,
        source=f"<bench avoid seed {seed}>")
    described, first = [], 0
    for f in features:
        described.append(f.describe(first))
        first += len(f.obstacles)
    layout = {"seed": seed, "tps": n_tps, "kinds": chosen, "heading_deg": heading,
              "wind": {"speed_m_s": wind.speed_m_s, "from_deg": wind.from_deg,
                       "turbulence_m_s": wind.turbulence_m_s},
              "features": described}
    return validated(scenario), layout


# ---------------------------------------------------------------------------------------------- runner
@dataclass
class FlightResult:
    seed: int
    kinds: list[str]
    summary: dict[str, Any]
    finished: bool
    daemon_failed: bool
    error: str
    wall_s: float
    by_kind: dict[str, dict[str, float | int | None]]  # kind -> collisions with it, min clearance to it
    speedup: float = 0.0  # the speedup of the flight that stands (after any flown again slower)

    @property
    def tps_missed(self) -> int:
        s = self.summary
        return max(0, int(s.get("tps_planned", 0)) - len(s.get("tps_visited", [])))

    @property
    def reason(self) -> str | None:
        """Why the flight failed (collision first: it is what the bench measures), or None."""
        s = self.summary
        if s.get("collisions", 0):
            return "collision"
        if self.daemon_failed:
            return "daemon_failed"
        if not self.finished:
            return "timeout"
        if self.tps_missed:
            return "tps_missed"
        if not s.get("completed", False) or not s.get("home_reached", False):
            return "timeout"  # finished yet not complete: the mission did not end as it should
        return None


def _feature_worlds(scenario: Scenario, layout: dict[str, Any]) -> list[tuple[str, Any]]:
    return [(f["kind"], replace(scenario, obstacle=tuple(scenario.obstacle[i] for i in f["obstacles"])).make_world())
            for f in layout["features"]]


def _per_kind(flight: Any, scenario: Scenario, layout: dict[str, Any]) -> dict[str, dict[str, float | int | None]]:
    """Each kind's own collisions and clearance: a collision counts for the feature nearest to it."""
    worlds = _feature_worlds(scenario, layout)
    track = np.array(flight.track, dtype=float).reshape(-1, 3)
    out: dict[str, dict[str, float | int | None]] = {}
    for kind, world in worlds:
        row = out.setdefault(kind, {"collisions": 0, "min_clearance_m": None})
        if len(track):
            c = float(world.clearance_many(track).min())
            row["min_clearance_m"] = c if row["min_clearance_m"] is None else min(c, row["min_clearance_m"])
    hits = flight.events.of_kind("collision") if flight.events is not None else []
    for e in hits:
        p = np.array([[e["e_m"], e["n_m"], e["alt_m"]]])
        nearest = min(worlds, key=lambda kw: float(kw[1].clearance_many(p)[0]))[0]
        out[nearest]["collisions"] += 1
    for row in out.values():
        if row["min_clearance_m"] is not None:
            row["min_clearance_m"] = round(row["min_clearance_m"], 2)
    return out


async def fly(scenario: Scenario, layout: dict[str, Any], *, speedup: float, config: Any,
              out: Path | None = None) -> FlightResult:
    """One flight of a generated scenario; with ``out`` its record, scenario.toml and layout.json stay there."""
    from pathguard.service.sim_flight import SimFlight

    seed = int(layout["seed"])
    wall0 = time.monotonic()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "scenario.toml").write_text(scenario_toml(scenario))
        (out / "layout.json").write_text(json.dumps(layout, indent=2) + "\n")
    finished, error = False, ""
    flight = SimFlight(scenario, out_dir=out, speedup=speedup, config=config, seed=seed)
    entered = False
    try:
        async with flight:
            entered = True
            finished = await flight.finished()
    except Exception as exc:  # a broken flight is a measured failure, not the end of the bench
        error = f"{type(exc).__name__}: {exc}"
        if not entered:  # __aexit__ did not run: stop what the start left running (the simulator thread)
            with contextlib.suppress(Exception):
                await flight.close()
    failed = bool(error) or (flight.events is not None and bool(flight.events.of_kind("daemon_failed")))
    if flight.daemon is None:
        summary = {"completed": False, "tps_planned": len(scenario.tp), "tps_visited": [], "collisions": 0,
                   "min_clearance_m": None, "home_reached": False}
    else:
        summary = flight.write_report(out) if out is not None else flight.summary()
    by_kind = _per_kind(flight, scenario, layout) if flight.events is not None else {}
    return FlightResult(seed, list(layout["kinds"]), summary, finished, failed, error,
                        round(time.monotonic() - wall0, 1), by_kind, speedup)


async def fly_honest(scenario: Scenario, layout: dict[str, Any], *, speedup: float, config: Any,
                     out: Path | None = None, slowest: float | None = None) -> FlightResult:
    """``fly``, again at half the speedup (down to SLOWEST_SPEEDUP) while its event loop fell behind the
    simulated clock: a lagging daemon reacts later than the aircraft's would, and its collisions are the
    machine's, not the daemon's. The last flight stands; its wall time counts every one flown."""
    from pathguard.service.sim_flight import SLOWEST_SPEEDUP, until_honest

    flown = await until_honest(lambda rung: fly(scenario, layout, speedup=rung, config=config, out=out),
                               lambda r: r.summary, speedup, SLOWEST_SPEEDUP if slowest is None else slowest)
    return replace(flown[-1], wall_s=round(sum(r.wall_s for r in flown), 1))


def _fast_forward_ok(r: FlightResult) -> bool | None:
    return (r.summary.get("loop_lag_ms") or {}).get("fast_forward_ok")


def _pct(values: Sequence[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 2) if len(values) else None


def report(results: Sequence[FlightResult], *, seed: int, speedup: float, wall_s: float) -> dict[str, Any]:
    clear = [float(r.summary["min_clearance_m"]) for r in results if r.summary.get("min_clearance_m") is not None]
    failures = []
    for r in results:
        if r.reason is None:
            continue
        row = {"seed": r.seed, "kinds": r.kinds, "collisions": r.summary.get("collisions", 0),
               "min_clearance_m": r.summary.get("min_clearance_m"), "tps_missed": r.tps_missed,
               "completed": bool(r.summary.get("completed")), "reason": r.reason,
               "collided_with": sorted(k for k, v in r.by_kind.items() if v["collisions"]),
               "fast_forward_ok": _fast_forward_ok(r), "speedup": r.speedup}
        if r.error:
            row["error"] = r.error
        failures.append(row)
    by_kind: dict[str, dict[str, Any]] = {}
    for kind in KINDS:
        rows = [r.by_kind[kind] for r in results if kind in r.by_kind]
        if rows:
            kc = [float(v["min_clearance_m"]) for v in rows if v["min_clearance_m"] is not None]
            by_kind[kind] = {"flights": len(rows), "collisions": int(sum(int(v["collisions"]) for v in rows)),
                             "clearance_p50_m": _pct(kc, 50)}
    walls = [r.wall_s for r in results]
    return {
        "bench": "avoid", "flights": len(results), "seed": seed, "speedup": speedup,
        "collisions": int(sum(int(r.summary.get("collisions", 0)) for r in results)),
        "flights_with_collision": sum(1 for r in results if r.summary.get("collisions", 0)),
        "clearance_m": {"p1": _pct(clear, 1), "p50": _pct(clear, 50),
                        "min": round(min(clear), 2) if clear else None},
        "tps_missed": sum(r.tps_missed for r in results),
        "not_completed": sum(1 for r in results if not r.summary.get("completed")),
        "home_not_reached": sum(1 for r in results if not r.summary.get("home_reached")),
        # flights whose event loop fell behind the simulated clock (even at the slowest speedup): they show a
        # slower daemon than the aircraft's
        "fast_forward_lagged": [r.seed for r in results if _fast_forward_ok(r) is False],
        # flights that stand at a lower speedup than asked, flown again there after their loop fell behind
        "flown_slower": {str(r.seed): r.speedup for r in results if r.speedup < speedup},
        "failures": failures, "by_kind": by_kind,
        "wall_s": round(wall_s, 1), "median_flight_wall_s": round(float(np.median(walls)), 1) if walls else None,
    }


# ---------------------------------------------------------------------------------------------- command
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--flights", type=int, default=20, help="flights to fly (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first flight; flight i uses seed + i (default 0)")
    p.add_argument("--speedup", type=float, default=SPEEDUP,
                   help=f"simulator speedup (default {SPEEDUP:g}); a flight whose event loop fell behind is flown "
                        "again at half of it, down to 5")
    p.add_argument("--keep-speedup", action="store_true",
                   help="fly every flight once at --speedup, even when its event loop fell behind")
    p.add_argument("--kinds", default=",".join(KINDS), metavar="K1,K2",
                   help=f"obstacle kinds to draw from (default all: {','.join(KINDS)})")
    p.add_argument("--max-tps", type=int, default=MAX_TPS,
                   help=f"most TPs per mission, {MIN_TPS}..{MAX_TPS} (default {MAX_TPS}; fewer: shorter flights)")
    p.add_argument("--cruise", type=float, default=None, metavar="M_S",
                   help="cruise airspeed (default the scenario default, 10 m/s)")
    p.add_argument("--bank", type=float, default=None, metavar="DEG", help="bank limit (default 45)")
    p.add_argument("--lidar-range", type=float, default=None, metavar="M", help="LIDAR range (default 40 m)")
    p.add_argument("--lidar-rate", type=float, default=None, metavar="HZ", help="LIDAR readings/s (default 500)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="keep each flight's record in DIR/<seed>/ (summary, pictures, scenario.toml to fly again)")


def _kinds(text: str) -> list[str]:
    from pathguard.errors import InputError

    kinds = [k.strip() for k in text.split(",") if k.strip()]
    for k in kinds:
        if k not in KINDS:
            raise InputError("--kinds", "", f"unknown kind {k!r}, expected some of {', '.join(KINDS)}")
    if not kinds:
        raise InputError("--kinds", "", f"found {text!r}, expected some of {', '.join(KINDS)}")
    return kinds


def _specs(args: argparse.Namespace) -> tuple[VehicleSpec, LidarSpec]:
    v, lidar = VehicleSpec(), LidarSpec()
    if args.cruise is not None:
        # the airspeed band follows cruise, so a faster aircraft is not refused for its default band
        v = replace(v, cruise_m_s=args.cruise, airspeed_min_m_s=min(v.airspeed_min_m_s, args.cruise),
                    airspeed_max_m_s=max(v.airspeed_max_m_s, args.cruise))
    if args.bank is not None:
        v = replace(v, bank_limit_deg=args.bank)
    if args.lidar_range is not None:
        lidar = replace(lidar, max_range_m=args.lidar_range)
    if args.lidar_rate is not None:
        lidar = replace(lidar, rate_hz=args.lidar_rate)
    return v, lidar


def main(args: argparse.Namespace) -> int:
    from pathguard.errors import InputError

    if args.flights < 1:
        raise InputError("--flights", "", f"found {args.flights!r}, expected at least 1")
    if not args.speedup > 0:
        raise InputError("--speedup", "", f"found {args.speedup!r}, expected a positive number")
    if not MIN_TPS <= args.max_tps <= MAX_TPS:
        raise InputError("--max-tps", "", f"found {args.max_tps!r}, expected {MIN_TPS}..{MAX_TPS}")
    kinds = _kinds(args.kinds)
    vehicle, lidar = _specs(args)
    generated = [generate(args.seed + i, kinds=kinds, max_tps=args.max_tps, vehicle=vehicle, lidar=lidar)
                 for i in range(args.flights)]  # all first: a bad flag fails before any flight
    cfg = common.config_from(args)
    out = Path(args.out) if args.out else None
    wall0 = time.monotonic()
    results: list[FlightResult] = []
    for scenario, layout in generated:  # one after another: the flight already keeps both cores busy
        where = out / str(layout["seed"]) if out is not None else None
        flight = fly if args.keep_speedup else fly_honest
        results.append(asyncio.run(flight(scenario, layout, speedup=args.speedup, config=cfg, out=where)))
    doc = report(results, seed=args.seed, speedup=args.speedup, wall_s=time.monotonic() - wall0)
    if args.json:
        common.print_json(doc)
        return 0
    common.say(f"{'seed':>5} {'tps':>3}  {'kinds':<34} {'coll':>4} {'clear m':>8} {'missed':>6} "
               f"{'done':>4} {'wall s':>6} {'x':>5}")
    for r in results:
        s = r.summary
        clear = "-" if s.get("min_clearance_m") is None else f"{s['min_clearance_m']:.1f}"
        common.say(f"{r.seed:>5} {s.get('tps_planned', 0):>3}  {','.join(r.kinds):<34} {s.get('collisions', 0):>4} "
                   f"{clear:>8} {r.tps_missed:>6} {'yes' if s.get('completed') else 'no':>4} {r.wall_s:>6.1f} "
                   f"{r.speedup:>5g}")
    c = doc["clearance_m"]
    common.say(f"{doc['flights']} flights: {doc['collisions']} collisions in {doc['flights_with_collision']} flights, "
               f"clearance p1 {c['p1']} m p50 {c['p50']} m min {c['min']} m, {doc['tps_missed']} TPs missed, "
               f"{doc['not_completed']} not completed, {doc['wall_s']} s")
    for kind, row in doc["by_kind"].items():
        common.say(f"  {kind:<13} {row['flights']:>3} flights {row['collisions']:>3} collisions "
                   f"clearance p50 {row['clearance_p50_m']} m")
    return 0
