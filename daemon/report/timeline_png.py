"""The flight against time: what the lidar saw, what it blocked, the mode flown, height and speed,
and the clearance kept, with the daemon's events marked across every panel, so a decision can be
read against the ranges that caused it and the clearance that followed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no display on a companion board or in CI
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from pathguard.report.record import SECTORS, FlightReview, Samples
from pathguard.report.route_png import save_figure

PANELS = ("sector ranges", "blocked", "mode", "altitude / airspeed", "clearance")
SECTOR_COLOURS = dict(zip(SECTORS, ("tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown"),
                          strict=True))
MODE_COLOURS = {"AUTO": "tab:blue", "GUIDED": "tab:orange", "RTL": "tab:red", "LOITER": "tab:purple",
                "CIRCLE": "tab:brown", "MANUAL": "tab:gray", "FBWA": "tab:olive", "FBWB": "tab:olive",
                "CRUISE": "tab:cyan", "TAKEOFF": "tab:green"}
OTHER_MODE_COLOURS = ("tab:pink", "tab:cyan", "gold", "lightseagreen", "slateblue", "peru")
# One look per event kind, the same on every panel; the kinds the brief singles out stand out most.
MARKER_STYLES: dict[str, dict[str, Any]] = {
    "decision": {"color": "tab:purple", "ls": "-", "lw": 1.3},
    "reroute": {"color": "tab:green", "ls": "--", "lw": 1.3},
    "nn_active": {"color": "tab:olive", "ls": "-.", "lw": 1.1},
    "sga_active": {"color": "tab:cyan", "ls": ":", "lw": 1.8},
    "failsafe": {"color": "tab:orange", "ls": "-", "lw": 2.0},
    "failsafe_cleared": {"color": "tab:orange", "ls": ":", "lw": 1.0},
    "collision": {"color": "red", "ls": "-", "lw": 2.6},
    "obstacle": {"color": "0.65", "ls": ":", "lw": 0.8},
    "climb": {"color": "tab:brown", "ls": "--", "lw": 1.0},
    "stand_down": {"color": "0.35", "ls": "-", "lw": 1.2},
    "upload_retry": {"color": "tab:pink", "ls": ":", "lw": 1.0},
    "upload_failed_loiter": {"color": "tab:pink", "ls": "-", "lw": 1.8},
    "reroute_failed": {"color": "darkred", "ls": "--", "lw": 1.5},
}
MARKER_NAMES = {"sga_active": "sga_active (replan)"}
MIN_LABEL_FRACTION = 0.04  # a mode band narrower than this share of the time axis goes unnamed


def _edges(t: np.ndarray) -> np.ndarray:
    """Sample i covers [t_i, t_i+1); the last one a typical period."""
    steps = np.diff(t)
    steps = steps[np.isfinite(steps) & (steps > 0)]
    return np.append(t, t[-1] + (float(np.median(steps)) if len(steps) else 0.2))


def _runs(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) indices of each stretch of True."""
    d = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _in_time_order(s: Samples) -> Samples:
    """The samples with a time, in time order (a NaN time sorts nowhere in particular)."""
    keep = np.flatnonzero(np.isfinite(s.t))
    keep = keep[np.argsort(s.t[keep], kind="stable")]
    if len(keep) == len(s) and (np.diff(keep) > 0).all():
        return s

    def pick(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: v[keep] for k, v in d.items()}

    return Samples(t=s.t[keep], e=s.e[keep], n=s.n[keep], alt=s.alt[keep], airspeed=s.airspeed[keep],
                   groundspeed=s.groundspeed[keep], mode=[s.mode[i] for i in keep], ranges=pick(s.ranges),
                   blocked=pick(s.blocked), block_m=pick(s.block_m), clearance_m=s.clearance_m[keep],
                   true_clearance_m=s.true_clearance_m[keep])


def _no_samples(ax: Axes) -> None:
    ax.text(0.5, 0.5, "no samples in the record", transform=ax.transAxes, ha="center", va="center",
            color="0.5", fontsize=9)


def _ranges(ax: Axes, s: Samples) -> None:
    handles = []
    for name in SECTORS:
        # NaN (no return) leaves a gap: a line across it would invent a reading.
        handles += ax.plot(s.t, s.ranges[name], "-", color=SECTOR_COLOURS[name], lw=1.2, label=name)
    for name in SECTORS:
        block = s.block_m[name]
        if not np.isfinite(block).any():
            continue
        if name == "head":
            handles += ax.plot(s.t, block, "--", color="black", lw=1.1, label="head block threshold")
        else:
            ax.plot(s.t, block, "--", color=SECTOR_COLOURS[name], lw=0.8, alpha=0.3, label=f"{name} block threshold")
    ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=len(handles))


def _blocked(ax: Axes, s: Samples) -> None:
    edges = _edges(s.t)
    for row, name in enumerate(SECTORS):
        starts, ends = _runs(s.blocked[name])
        y = len(SECTORS) - 1 - row  # head on top, as in the ranges' legend
        ax.broken_barh(list(zip(edges[starts], edges[ends] - edges[starts], strict=True)), (y - 0.4, 0.8),
                       facecolors=SECTOR_COLOURS[name])


def _modes(ax: Axes, s: Samples, span_s: float) -> None:
    spans = s.mode_spans()
    others: dict[str, str] = {}
    for i, (start, end, mode) in enumerate(spans):
        if i == len(spans) - 1:
            end = float(_edges(s.t)[-1])  # the last band lasts its last sample, not zero
        colour = MODE_COLOURS.get(mode) or others.setdefault(mode, OTHER_MODE_COLOURS[len(others) %
                                                                                     len(OTHER_MODE_COLOURS)])
        ax.axvspan(start, end, color=colour, alpha=0.35, lw=0)
        if end - start >= MIN_LABEL_FRACTION * span_s:
            ax.text((start + end) / 2, 0.5, mode, ha="center", va="center", fontsize=8, clip_on=True)


def _altitude_speed(ax: Axes, s: Samples) -> None:
    handles = ax.plot(s.t, s.alt, "-", color="tab:blue", lw=1.2, label="altitude")
    speed = ax.twinx()
    handles += speed.plot(s.t, s.airspeed, "-", color="tab:orange", lw=1.1, label="airspeed")
    if np.isfinite(s.groundspeed).any():
        handles += speed.plot(s.t, s.groundspeed, ":", color="tab:orange", lw=1.0, alpha=0.6, label="groundspeed")
    speed.set_ylabel("airspeed (m/s)")
    ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=len(handles))


def _clearance(ax: Axes, s: Samples, safety_m: float) -> None:
    handles = []
    if np.isfinite(s.clearance_m).any():
        handles += ax.plot(s.t, s.clearance_m, "-", color="darkorange", lw=1.2, label="to nearest known obstacle")
    if np.isfinite(s.true_clearance_m).any():
        handles += ax.plot(s.t, s.true_clearance_m, "-", color="tab:red", lw=1.2, label="to nearest true obstacle")
    handles.append(ax.axhline(safety_m, ls="--", color="0.3", lw=1.0, label=f"safety radius {safety_m:g} m"))
    ax.axhline(0.0, color="black", lw=0.6)
    values = np.concatenate([s.clearance_m, s.true_clearance_m])
    values = values[np.isfinite(values)]
    if len(values):
        # Far from every obstacle the clearance runs to hundreds of metres; the close passes matter.
        top = min(float(values.max()), max(8 * safety_m, 150.0))
        ax.set_ylim(min(0.0, float(values.min())) - 2.0, top + 5.0)
    ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=len(handles))


def _decision_label(event: dict[str, Any]) -> str:
    parts = [f"case {event['case']}" if event.get("case") is not None else "",
             str(event.get("decision") or "")]
    return " ".join(p for p in parts if p) or "decision"


def _markers(review: FlightReview, axes: list[Axes], mode_ax: Axes, top: Axes) -> list[Line2D]:
    """Event lines on every panel; returns one legend handle per kind drawn."""
    kinds: dict[str, Line2D] = {}
    for t, kind, event in review.markers():
        if not np.isfinite(t):
            continue
        if kind == "tp_reached":
            mode_ax.plot([t], [0.06], marker="^", ms=6, color="black", ls="none", gid="marker:tp_reached",
                         transform=mode_ax.get_xaxis_transform(), clip_on=False)
            if event.get("tp") is not None:
                mode_ax.text(t, 0.15, str(event["tp"]), transform=mode_ax.get_xaxis_transform(), fontsize=6,
                             ha="center", va="bottom")
            kinds.setdefault(kind, Line2D([], [], marker="^", ms=6, color="black", ls="none", label="tp reached"))
            continue
        style = MARKER_STYLES.get(kind, {"color": "0.5", "ls": ":", "lw": 0.8})
        for ax in axes:
            ax.axvline(t, gid=f"marker:{kind}", zorder=5, **style)
        if kind == "decision":
            top.text(t, 0.97, _decision_label(event), transform=top.get_xaxis_transform(), rotation=90, ha="right",
                     va="top", fontsize=7, color=style["color"], clip_on=True)
        kinds.setdefault(kind, Line2D([], [], label=MARKER_NAMES.get(kind, kind), **style))
    return list(kinds.values())


def timeline_figure(review: FlightReview, *, safety_m: float = 10.0) -> Figure:
    """The timeline as a Figure: five panels over one time axis (titles as in ``PANELS``)."""
    s = _in_time_order(review.samples)
    fig = Figure(figsize=(12, 10), dpi=110, layout="constrained")
    axes = list(fig.subplots(len(PANELS), 1, sharex=True,
                             gridspec_kw={"height_ratios": [3.0, 1.4, 0.8, 2.0, 2.0]}))
    ranges_ax, blocked_ax, mode_ax, alt_ax, clearance_ax = axes
    times = np.concatenate([s.t, [t for t, _, _ in review.markers()]])
    times = times[np.isfinite(times)]
    lo, hi = (float(times.min()), float(times.max())) if len(times) else (0.0, 1.0)
    pad = max(0.01 * (hi - lo), 0.5)  # a marker at either end stays visible
    lo, hi = lo - pad, hi + pad
    if len(s):
        _ranges(ranges_ax, s)
        _blocked(blocked_ax, s)
        _modes(mode_ax, s, hi - lo)
        _altitude_speed(alt_ax, s)
        _clearance(clearance_ax, s, safety_m)
    else:
        for ax in axes:
            _no_samples(ax)
        clearance_ax.axhline(safety_m, ls="--", color="0.3", lw=1.0, label=f"safety radius {safety_m:g} m")
    for ax, name in zip(axes, PANELS, strict=True):
        ax.set_title(name, fontsize=9)
        ax.grid(True, alpha=0.3)
    ranges_ax.set_ylabel("range (m)")
    blocked_ax.set_yticks(range(len(SECTORS)), list(reversed(SECTORS)), fontsize=7)
    blocked_ax.set_ylim(-0.6, len(SECTORS) - 0.4)
    mode_ax.set_yticks([])
    mode_ax.set_ylim(0.0, 1.0)
    alt_ax.set_ylabel("altitude (m)")
    clearance_ax.set_ylabel("clearance (m)")
    clearance_ax.set_xlabel("time (s)")
    clearance_ax.set_xlim(lo, hi)
    handles = _markers(review, axes, mode_ax, ranges_ax)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 8), fontsize=8,
                   title="events", title_fontsize=8)
    title = f"{review.name}: timeline"
    if review.problems:
        # A picture drawn from a damaged record says so, rather than look complete.
        title += f" ({len(review.problems)} problem(s) reading the record)"
    fig.suptitle(title, fontsize=11)
    return fig


def draw_timeline(review: FlightReview, path: str | Path, *, safety_m: float = 10.0) -> None:
    """Write the timeline picture (PNG) to ``path``, atomically."""
    save_figure(timeline_figure(review, safety_m=safety_m), path)
