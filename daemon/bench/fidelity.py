"""`pathguard bench fidelity`: the built-in simulator against real ArduPlane SITL, scenario by scenario.

The same scenario (Home, takeoff heading, aircraft, wind) is flown by the unchanged daemon on both:
the built-in simulator and ArduPilot's own SITL. Compared per scenario: the outcome (TP order,
decisions, reroute count), flight time and flown distance, and the distance between the two tracks
matched by along-track progress; and, from the flights themselves, the aircraft's behaviour: turn
radius at the bank limit, roll-in time, climb rate, takeoff distance and mission upload time per
item. ArduPlane is the reference: a difference is the built-in simulator's to close.
"""

from __future__ import annotations

import argparse
import asyncio
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from pathguard.commands import common
from pathguard.planning.problem import cumulative_m
from pathguard.sim.params import Params

HELP = "built-in simulator vs ArduPlane SITL on the same scenarios: outcome, time, distance, track, physics"
# no_obstacle: takeoff and 90-degree turns; figure6: a GUIDED reposition and NN reroute; left_turn: a
# reroute to a side; climb: a climb over a low obstacle.
SCENARIOS = ("no_obstacle", "figure6", "left_turn", "climb")
TARGETS = {"time_diff_pct": 5.0, "distance_diff_pct": 5.0, "track_p95_m": 15.0}
CLIMB_OUT_M = 200.0
TRACK_WINDOW_M = 100.0  # along-track: wider than 5 % of a flight's length, narrower than the loops it flies


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sitl", default="", metavar="PATH",
                   help="the arduplane SITL binary (default $PATHGUARD_SITL_BIN or ../shared/sitl/arduplane)")
    p.add_argument("--speedup", type=float, default=10.0, help="both simulators' speedup (default 10)")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), metavar="NAME")


async def fly(name: str, speedup: float, sitl_binary: str | None) -> dict[str, Any]:
    """One flight of ``name``: built-in (``sitl_binary`` None) or SITL; summary, events and samples."""
    from pathguard.service.sim_flight import SimFlight
    from pathguard.sim.scenario import load_scenario
    from pathguard.sim.sitl import ArduPlaneSitl

    scenario = load_scenario(name)
    if sitl_binary is None:
        async with SimFlight(scenario, speedup=speedup) as flight:
            await flight.finished()
            return _flown(flight)
    sitl = ArduPlaneSitl.for_scenario(scenario, binary=sitl_binary or None, speedup=speedup)
    async with sitl, SimFlight(scenario, speedup=speedup, autopilot_url=sitl.url) as flight:
        await flight.finished()
        return _flown(flight)


def _flown(flight: Any) -> dict[str, Any]:
    return {"summary": flight.summary(), "events": list(flight.events.events),
            "samples": np.array(flight.samples, dtype=float).reshape(-1, 6),
            "bank_limit_deg": flight.daemon.vehicle.aircraft.bank_limit_deg if flight.daemon.vehicle else math.nan,
            "takeoff_alt_m": flight.scenario.mission.takeoff_alt_m}


# ---------------------------------------------------------------------------------------------- comparison
def airborne(samples: np.ndarray) -> np.ndarray:
    """From the first moving sample (the takeoff roll) on."""
    moving = np.nonzero(samples[:, 5] > 1.0)[0]
    return samples[moving[0]:] if len(moving) else samples[:0]


def _resampled(xy: np.ndarray, along: Callable[[float], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The track at the along-track distances ``along(length)`` gives: (those distances, the points there)."""
    s = cumulative_m(xy)
    u = along(s[-1])
    return u, np.column_stack([np.interp(u, s, xy[:, 0]), np.interp(u, s, xy[:, 1])])


def _stats(d: np.ndarray) -> dict[str, float | None]:
    return {"p50": round(float(np.percentile(d, 50)), 1), "p95": round(float(np.percentile(d, 95)), 1),
            "max": round(float(d.max()), 1)}


def track_distance_m(a: np.ndarray, b: np.ndarray, window_m: float = TRACK_WINDOW_M,
                     step_m: float = 2.0) -> dict[str, float | None]:
    """How far apart two tracks run (p50/p95/max): from every point of each, the nearest point of the other
    within ``window_m`` of the same fraction of its along-track length. The window keeps a point to the
    same part of the flight (not a later leg crossing it); within it, a track a few per cent longer is not
    counted as apart (``same_fraction_m`` does that; flight time and distance are compared on their own)."""
    if len(a) < 2 or len(b) < 2:
        return {"p50": None, "p95": None, "max": None}
    ua, pa = _resampled(a[:, 1:3], lambda length: np.arange(0.0, length + step_m, step_m))
    ub, pb = _resampled(b[:, 1:3], lambda length: np.arange(0.0, length + step_m, step_m))
    out = []
    for p, up, q, uq in ((pa, ua, pb, ub), (pb, ub, pa, ua)):
        centre = up * (uq[-1] / max(up[-1], 1e-9))
        lo = np.searchsorted(uq, centre - window_m)
        hi = np.minimum(np.searchsorted(uq, centre + window_m, side="right"), len(uq))
        width = int((hi - lo).max())
        j = lo[:, None] + np.arange(width)[None, :]
        inside = j < hi[:, None]
        j = np.minimum(j, len(uq) - 1)
        d = np.hypot(q[j, 0] - p[:, 0, None], q[j, 1] - p[:, 1, None])
        out.append(np.where(inside, d, np.inf).min(axis=1))
    return _stats(np.concatenate(out))


def same_fraction_m(a: np.ndarray, b: np.ndarray, n: int = 1000) -> dict[str, float | None]:
    """Distances between two tracks at the same fraction of their along-track length (p50/p95/max): a
    difference in length anywhere shows as distance everywhere after it."""
    if len(a) < 2 or len(b) < 2:
        return {"p50": None, "p95": None, "max": None}
    _, pa = _resampled(a[:, 1:3], lambda length: np.linspace(0.0, length, n))
    _, pb = _resampled(b[:, 1:3], lambda length: np.linspace(0.0, length, n))
    return _stats(np.hypot(*(pa - pb).T))


def _circle_fit(xy: np.ndarray) -> float | None:
    """Least-squares circle radius through points (Kasa's fit)."""
    if len(xy) < 5:
        return None
    x, y = xy[:, 0], xy[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    c, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    r2 = c[2] + (c[0] / 2) ** 2 + (c[1] / 2) ** 2
    return float(math.sqrt(r2)) if r2 > 0 else None


def physics(flown: dict[str, Any]) -> dict[str, float | None]:
    """The aircraft's behaviour as the flight shows it."""
    s = airborne(flown["samples"])
    out: dict[str, Any] = {"turn_radius_m": None, "roll_in_s": None, "climb_rate_m_s": None,
                           "takeoff_distance_m": None, "climb_out_m_s": None, "upload_ms_per_item": None,
                           "takeoff_turn": None}
    if len(s) < 10:
        return out
    t, xy, alt, roll = s[:, 0], s[:, 1:3], s[:, 3], s[:, 4]
    # The first turn after the climb-out: back over Home, dead astern, it goes either way on ArduPlane
    # (a sub-metre drift of the climb decides), and a flight that turned the other way is ~2 turn
    # diameters off the other for the length of that turn.
    banked = np.flatnonzero((alt >= flown["takeoff_alt_m"] - 5.0) & (np.abs(roll) > 20.0))
    if len(banked):
        out["takeoff_turn"] = "right" if roll[banked[0]] > 0 else "left"
    limit = flown["bank_limit_deg"]
    steady = np.abs(roll) >= 0.85 * limit
    if steady.any():
        # The longest run of samples at the bank limit: the steady part of one turn.
        edges = np.flatnonzero(np.diff(np.concatenate([[0], steady.astype(int), [0]])))
        runs = edges.reshape(-1, 2)
        i0, i1 = max(runs, key=lambda r: r[1] - r[0])
        radius = _circle_fit(xy[i0:i1])
        out["turn_radius_m"] = None if radius is None else round(radius, 1)
        first = runs[0][0]
        level = np.flatnonzero(np.abs(roll[:first]) < 5.0)
        if len(level):
            out["roll_in_s"] = round(float(t[first] - t[level[-1]]), 2)
    window = max(1, int(np.searchsorted(t, t[0] + 3.0)))
    if len(t) > window:
        rates = (alt[window:] - alt[:-window]) / np.maximum(1e-6, t[window:] - t[:-window])
        out["climb_rate_m_s"] = round(float(rates.max()), 2)
    up = np.flatnonzero(alt >= flown["takeoff_alt_m"] - 1.0)
    if len(up):
        out["takeoff_distance_m"] = round(float(np.hypot(*(xy[up[0]] - xy[0]))), 1)
    # How fast the climb-out still flies CLIMB_OUT_M past TKOFF_LVL_ALT (by distance flown, which a SITL clock
    # running slow under load does not move): ~21 m/s at full throttle on SITL's airframe, ~15 with TECS
    # holding the airspeed (TKOFF_OPTIONS bit 0)
    lvl = np.flatnonzero(alt >= Params()["TKOFF_LVL_ALT"])  # ArduPlane's default, as both simulators fly it
    if len(lvl):
        along = cumulative_m(xy[lvl[0]:])
        later = np.flatnonzero(along >= CLIMB_OUT_M)
        if len(later):
            out["climb_out_m_s"] = round(float(s[lvl[0] + later[0], 5]), 1)
    per_item = [e["upload_ms"] / e["items"] for e in flown["events"] if e["kind"] == "upload" and e.get("items")]
    if per_item:
        out["upload_ms_per_item"] = round(float(np.median(per_item)), 2)
    return out


def outcome(flown: dict[str, Any]) -> dict[str, Any]:
    s = flown["summary"]
    return {"completed": s["completed"], "collisions": s["collisions"], "tps_visited": s["tps_visited"],
            "decisions": [e["decision"] for e in flown["events"] if e["kind"] == "decision"][:1],
            "reroutes": s["reroutes"], "flight_time_s": s["flight_time_s"], "distance_m": s["distance_m"]}


def compare(name: str, builtin: dict[str, Any], sitl: dict[str, Any]) -> dict[str, Any]:
    a, b = outcome(builtin), outcome(sitl)
    same = {"tp_order": a["tps_visited"] == b["tps_visited"], "first_decision": a["decisions"] == b["decisions"],
            "reroutes": a["reroutes"] == b["reroutes"], "completed": a["completed"] and b["completed"],
            "no_collision": a["collisions"] == 0 == b["collisions"]}

    def pct(x: float, ref: float) -> float | None:
        return round(100.0 * abs(x - ref) / ref, 1) if ref else None

    flown_a, flown_b = airborne(builtin["samples"]), airborne(sitl["samples"])
    track = track_distance_m(flown_a, flown_b)
    pa, pb = physics(builtin), physics(sitl)
    diff = {"time_diff_pct": pct(a["flight_time_s"], b["flight_time_s"]),
            "distance_diff_pct": pct(a["distance_m"], b["distance_m"]), "track_m": track,
            "same_fraction_m": same_fraction_m(flown_a, flown_b),
            "same_takeoff_turn": pa["takeoff_turn"] is not None and pa["takeoff_turn"] == pb["takeoff_turn"]}
    met = {"same_outcome": all(same.values()),
           "time": diff["time_diff_pct"] is not None and diff["time_diff_pct"] <= TARGETS["time_diff_pct"],
           "distance": diff["distance_diff_pct"] is not None
           and diff["distance_diff_pct"] <= TARGETS["distance_diff_pct"],
           "track": track["p95"] is not None and track["p95"] <= TARGETS["track_p95_m"]}
    return {"scenario": name, "same": same, **diff, "builtin": {**a, **pa}, "sitl": {**b, **pb}, "targets_met": met}


def main(args: argparse.Namespace) -> int:
    from pathguard.errors import InputError
    from pathguard.sim.sitl import find_sitl_binary

    common.config_from(args)
    if not args.sitl and find_sitl_binary()[0] is None:
        raise InputError("--sitl", "", find_sitl_binary()[1])
    rows = []
    for name in args.scenarios:
        builtin = asyncio.run(fly(name, args.speedup, None))
        sitl = asyncio.run(fly(name, args.speedup, args.sitl))
        rows.append(compare(name, builtin, sitl))
    result = {"benchmark": "fidelity", "speedup": args.speedup, "targets": TARGETS, "scenarios": rows,
              "same_outcome_everywhere": all(r["targets_met"]["same_outcome"] for r in rows)}
    if args.json:
        common.print_json(result)
    else:
        for r in rows:
            common.say(f"{r['scenario']:12s} same outcome {r['targets_met']['same_outcome']}  "
                       f"time {r['time_diff_pct']} %  distance {r['distance_diff_pct']} %  "
                       f"track p95 {r['track_m']['p95']} m  takeoff turn {r['builtin']['takeoff_turn']}/"
                       f"{r['sitl']['takeoff_turn']}")
    return 0
