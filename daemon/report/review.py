"""A flight record reviewed: its two pictures drawn again and a short account in words."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from pathguard.report.record import FlightReview, load_record


def draw_record(folder: str | Path, out_dir: str | Path | None = None) -> tuple[FlightReview, dict[str, Path]]:
    """Read the record in ``folder`` and write its ``route.png`` and ``timeline.png`` (into ``out_dir``,
    default the record itself)."""
    from pathguard.report.pictures import draw_pictures  # matplotlib: only when drawing

    review = load_record(folder)
    return review, draw_pictures(review, out_dir)


def _fmt(value: object, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value}{unit}"


def describe(review: FlightReview) -> str:
    """The flight in a few lines: outcome, TPs, avoidance, failsafes, and what the record lacks."""
    s, t = review.summary, review.samples
    lines = [f"{review.kind} record {review.folder}: {review.name}"]
    visited, planned = s.get("tps_visited") or [], s.get("tps_planned", len(review.labels))
    outcome = "completed" if s.get("completed") else "NOT completed"
    if review.kind == "run" and s.get("stop_reason"):
        outcome += f" (stopped: {s['stop_reason']})"
    if s.get("failure"):
        outcome += f" (failed: {s['failure']})"
    lines.append(f"  {outcome}; TPs visited {len(visited)}/{planned}: {' '.join(map(str, visited))}")
    duration = s.get("flight_time_s", s.get("duration_s"))
    if len(t):
        duration = duration if duration is not None else round(float(t.t[-1] - t.t[0]), 1)
        finite_alt = t.alt[~np.isnan(t.alt)]
        finite_air = t.airspeed[~np.isnan(t.airspeed)]
        alt = f"{finite_alt.min():.0f}-{finite_alt.max():.0f} m" if len(finite_alt) else "-"
        air = f"{finite_air.mean():.1f} m/s mean" if len(finite_air) else "-"
        lines.append(f"  flight {_fmt(duration, ' s')}, {_fmt(s.get('distance_m'), ' m')}; altitude {alt}, "
                     f"airspeed {air}; {len(t)} samples")
    else:
        lines.append(f"  flight {_fmt(duration, ' s')}; no samples in the record")
    lines.append(f"  reroutes {s.get('reroutes', 0)}, replans {s.get('replans', 0)}, collisions "
                 f"{_fmt(s.get('collisions'))}, min clearance {_fmt(s.get('min_clearance_m'), ' m')}")
    kinds = Counter(e.get("kind") for e in review.events)
    for event in review.events:
        when = review.event_time(event)
        match event.get("kind"):
            case "obstacle":
                lines.append(f"  {when:7.1f} s  obstacle {event.get('sector')} {_fmt(event.get('range_m'), ' m')}")
            case "decision":
                lines.append(f"  {when:7.1f} s  decision: Table 1 case {event.get('case')} ({event.get('bits')}) "
                             f"-> {event.get('decision')}")
            case "reroute":
                lines.append(f"  {when:7.1f} s  reroute {event.get('side')} to {event.get('next_tp')}")
            case "sga_active":
                lines.append(f"  {when:7.1f} s  replanned route active")
            case "failsafe" | "failsafe_cleared" | "stand_down" | "collision" | "upload_failed_loiter":
                detail = {k: v for k, v in event.items() if k not in ("t_s", "sim_t_s", "kind")}
                lines.append(f"  {when:7.1f} s  {event['kind']} {detail}")
    known = review.known_obstacles
    if known:
        lines.append(f"  obstacles known at the end: {len(known)}")
    lines.append(f"  events {sum(kinds.values())}: " + ", ".join(f"{k} {n}" for k, n in kinds.most_common(6)))
    for problem in review.problems:
        lines.append(f"  problem: {problem}")
    return "\n".join(lines)

