"""`pathguard bench faults`: the whole fault matrix flown in the built-in simulator, one flight per fault.

Per fault: was it handled (the outcome the fault suite asserts), how long recovery took (simulated
seconds from the fault to the event that shows recovery), and whether the mission completed.
The resource run adds RSS growth and queue sizes at 5000 LIDAR readings/s over 10 simulated minutes.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pathguard.commands import common
from pathguard.configuration import Config
from pathguard.errors import InputError

HELP = "fault matrix: per fault handled yes/no, time to recover, mission completed; RSS at 5000 readings/s"

FAULTS_DIR = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "faults"
SPEEDUP = 25.0
SERVICE_SPEEDUP = 10.0  # `pathguard run` keeps wall time: its reflex and timeouts stretch by the speedup

Events = list[dict[str, Any]]


def _first(events: Events, kind: str, after_t: float = -1.0, pred: Callable[[dict], bool] | None = None
           ) -> dict | None:
    for e in events:
        if e["kind"] == kind and e["sim_t_s"] >= after_t and (pred is None or pred(e)):
            return e
    return None


def _auto_only_on_verified(events: Events) -> bool:
    verified = True
    for e in events:
        if e["kind"] == "upload":
            verified = e["verified"] or e.get("restored_last_verified", False)
        if e["kind"] == "mode" and e["mode"] == "AUTO" and not verified:
            return False
    return True


def newest_epoch_flies(events: Events) -> bool:
    """Every plan made active (NN or SGA) belongs to the newest epoch of its time: no stale plan flew."""
    newest = 0
    for e in events:
        if e["kind"] in ("obstacle", "decision"):
            newest = max(newest, e["epoch"])
        if e["kind"] in ("nn_active", "sga_active") and e["epoch"] != newest:
            return False
    return True


@dataclass(frozen=True)
class Case:
    """One row of the matrix: a scenario, what recovery looks like, and what "handled" means."""

    name: str
    scenario: str
    recovered: Callable[[Events, float], dict | None]  # the event that shows recovery, after the fault
    handled: Callable[[Events, dict], bool]
    failsafe: str | None = None  # avoidance.lidar_failsafe override
    pilot_auto_after_s: float | None = None  # wall seconds after stand_down the pilot re-selects AUTO
    takes_effect: str | None = None  # the event at which an armed fault bites (recovery counts from it)


def _verified_upload(ev: Events, t: float) -> dict | None:
    return _first(ev, "upload", t, lambda e: e["verified"])


CASES = (
    Case("link_drop (cruise)", "link_drop_cruise", lambda ev, t: _first(ev, "mission_reverified", t),
         lambda ev, s: bool(_first(ev, "link_lost")) and s["link"]["recoveries"][:1] != []),
    Case("link_drop (upload)", "link_drop_upload", lambda ev, t: _first(ev, "link_restored", t),
         lambda ev, s: _auto_only_on_verified(ev) and bool(_first(ev, "link_lost"))),
    Case("lidar_stale (continue_raised)", "lidar_stale", lambda ev, t: _first(ev, "failsafe_cleared", t),
         lambda ev, s: s["failsafes"] == 1 and bool(_first(ev, "failsafe_cleared"))),
    Case("lidar_stale (rtl)", "lidar_stale", lambda ev, t: _first(ev, "failsafe_cleared", t),
         lambda ev, s: bool(_first(ev, "mode", pred=lambda e: e["mode"] == "RTL")) and s["failsafes"] == 1,
         failsafe="rtl"),
    Case("lidar_disconnect (loiter)", "lidar_disconnect", lambda ev, t: _first(ev, "failsafe_cleared", t),
         lambda ev, s: bool(_first(ev, "mode", pred=lambda e: e["mode"] == "LOITER")) and s["failsafes"] == 1,
         failsafe="loiter"),
    Case("lidar_garbage (40 %)", "lidar_garbage", lambda ev, t: None,
         lambda ev, s: s["reroutes"] == 0 and s["lidar"]["errors"].get("checksum", 0) > 0),
    Case("lidar_spike", "lidar_spike", lambda ev, t: None, lambda ev, s: s["reroutes"] == 0),
    Case("worker_kill", "worker_kill", lambda ev, t: _first(ev, "sga_active", t),
         lambda ev, s: s["worker_restarts"] >= 1 and bool(_first(ev, "worker_failed")), takes_effect="worker_failed"),
    Case("worker_hang", "worker_hang", lambda ev, t: _first(ev, "sga_active", t),
         lambda ev, s: s["worker_restarts"] >= 1 and bool(_first(ev, "worker_failed")), takes_effect="worker_failed"),
    Case("upload_reject (NACK)", "upload_reject", _verified_upload,
         lambda ev, s: _auto_only_on_verified(ev) and bool(_first(ev, "upload", pred=lambda e: not e["verified"]))),
    Case("upload_reject (every retry)", "upload_reject_all", _verified_upload,
         lambda ev, s: _auto_only_on_verified(ev)),
    Case("upload_reject (timeout)", "upload_timeout", _verified_upload, lambda ev, s: _auto_only_on_verified(ev)),
    Case("upload_reject (LOITER)", "upload_loiter", lambda ev, t: _first(ev, "plan_active", t),
         lambda ev, s: _auto_only_on_verified(ev) and not _first(ev, "stand_down")
         and bool(_first(ev, "upload_failed_loiter"))),
    Case("autopilot_reboot", "autopilot_reboot", lambda ev, t: _first(ev, "resume", t),
         lambda ev, s: s["link"]["reboots"] == 1 and not _first(ev, "stand_down")),
    Case("mode_override (FBWA)", "mode_override", lambda ev, t: _first(ev, "resume", t),
         lambda ev, s: newest_epoch_flies(ev) and bool(_first(ev, "stand_down")), pilot_auto_after_s=2.0),
    Case("two obstacles (epochs)", "../two_obstacles", lambda ev, t: None,
         lambda ev, s: newest_epoch_flies(ev) and s["replans"] >= 1),
    Case("new obstacle during a replan", "replan_overtaken", lambda ev, t: _first(ev, "sga_active", t),
         lambda ev, s: newest_epoch_flies(ev) and bool(_first(ev, "replan_cancelled"))
         and s["worker_restarts"] == 0, takes_effect="replan_cancelled"),
)


def case_folder(out: Path | None, case: Case) -> Path | None:
    """Where a fault's flight record is kept (``--out``): one folder per row."""
    if out is None:
        return None
    return out / re.sub(r"[^0-9A-Za-z]+", "_", case.name).strip("_")


async def _fly(case: Case, base: Config, speedup: float, out: Path | None = None) -> dict[str, Any]:
    from pathguard.testing import SimHarness

    cfg = base
    if case.failsafe:
        cfg = replace(base, avoidance=replace(base.avoidance, lidar_failsafe=case.failsafe))
    wall0 = time.monotonic()
    async with SimHarness(FAULTS_DIR / f"{case.scenario}.toml", speedup=speedup, config=cfg,
                          out_dir=case_folder(out, case)) as h:
        if case.pilot_auto_after_s is not None:
            await h.wait_for("stand_down", timeout=60)
            await asyncio.sleep(case.pilot_auto_after_s)
            h.sim.set_mode(10)  # the pilot hands back to AUTO
        finished = await h.finished(timeout=120)
        summary = h.summary()
        events = list(h.events)
    return fault_row(case, events, summary, finished, wall0)


def _handled(case: Case, events: Events, summary: dict[str, Any]) -> bool:
    try:
        return case.handled(events, summary)
    except KeyError:  # a flight that ended before its summary had the figures the rule reads
        return False


def fault_row(case: Case, events: Events, summary: dict[str, Any], finished: bool, wall0: float) -> dict[str, Any]:
    """One row of the matrix from a flight's events (``sim_t_s`` on the autopilot's clock) and summary."""
    faults = [e for e in events if e["kind"] == "fault_injected"]
    t_fault = faults[0]["sim_t_s"] if faults else 0.0
    if case.takes_effect is not None:
        bite = _first(events, case.takes_effect, t_fault)
        t_fault = bite["sim_t_s"] if bite else t_fault
    recovery = case.recovered(events, t_fault)
    return {
        "fault": case.name, "scenario": case.scenario.lstrip("./"),
        "handled": bool(finished and _handled(case, events, summary) and summary["collisions"] == 0),
        "recover_s": round(recovery["sim_t_s"] - t_fault, 1) if recovery else None,
        "recovered_by": recovery["kind"] if recovery else None,
        "completed": summary["completed"], "reroutes": summary["reroutes"], "replans": summary["replans"],
        "uploads": summary.get("uploads", {}), "wall_s": round(time.monotonic() - wall0, 1),
    }


def rss_kib() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


async def resource_run(base: Config, *, speedup: float = 15.0, sim_minutes: float = 10.0,
                       rate_hz: float = 5000.0) -> dict[str, Any]:
    """Fly the long resource scenario with the LIDAR at ``rate_hz`` and sample RSS and queue sizes."""
    from pathguard.sim.scenario import load_scenario
    from pathguard.testing import SimHarness

    sc = load_scenario(FAULTS_DIR / "resource_5khz.toml")
    sc = replace(sc, lidar=replace(sc.lidar, rate_hz=rate_hz))
    samples: list[dict[str, Any]] = []
    async with SimHarness(sc, speedup=speedup, config=base) as h:
        await h.wait_for("mission_started", timeout=60)
        t0 = h.sim.sim_time_s
        r0 = h.daemon.reader.readings
        while h.sim.sim_time_s - t0 < sim_minutes * 60.0 and not h.flight._tasks[0].done():
            await asyncio.sleep(1.0)
            gc.collect()
            d, v = h.daemon, h.daemon.vehicle
            samples.append({
                "sim_s": round(h.sim.sim_time_s - t0, 1), "rss_kib": rss_kib(), "tasks": len(asyncio.all_tasks()),
                "readings": d.reader.readings - r0, "driver_dropped": d.driver.status.dropped,
                "events": len(h.events), "statustexts": len(v.statustexts),
                "mavsdk_callbacks": sum(len(getattr(p, "_callbacks", ()) or ()) for p in (v._direct, v._mission)),
                "obstacles": len(d.decision.obstacles.obstacles),
            })
        summary = h.summary()
    flown_s = samples[-1]["sim_s"] if samples else 0.0
    warm = samples[min(len(samples) - 1, max(0, len(samples) // 5))] if samples else {}
    last = samples[-1] if samples else {}
    return {
        "speedup": speedup, "rate_hz_asked": rate_hz, "simulated_s": flown_s,
        "readings": last.get("readings", 0),
        "readings_per_sim_s": round(last.get("readings", 0) / max(1e-9, flown_s), 1),
        "rss_kib_after_warmup": warm.get("rss_kib"), "rss_kib_end": last.get("rss_kib"),
        "rss_growth_kib": (last.get("rss_kib", 0) - warm.get("rss_kib", 0)) if samples else None,
        "tasks_max": max((s["tasks"] for s in samples), default=0),
        "tasks_end": last.get("tasks"), "mavsdk_callbacks_max": max((s["mavsdk_callbacks"] for s in samples),
                                                                      default=0),
        "events_end": last.get("events"), "driver_dropped": last.get("driver_dropped"),
        "completed": summary["completed"], "samples": samples,
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speedup", type=float, default=None,
                   help=f"simulator speedup (default {SPEEDUP:g}; with --service {SERVICE_SPEEDUP:g})")
    p.add_argument("--service", action="store_true",
                   help="fly each fault through `pathguard run` as a child process (as systemd starts it) "
                        "instead of the daemon in this process")
    p.add_argument("--only", nargs="*", default=None, metavar="SCENARIO",
                   help="run only these fault scenarios (file stems in config/scenarios/faults)")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="keep each fault's flight record in DIR/<fault> (with --service: the run's folder, "
                        "its config, log and state)")
    p.add_argument("--no-resource", action="store_true",
                   help="skip the 10-minute 5000 readings/s resource run (in-process; never run with --service)")


async def _run(cfg: Config, speedup: float, only: list[str] | None, resource: bool, service: bool,
               out: Path | None = None) -> dict[str, Any]:
    fly = _fly
    if service:
        from pathguard.bench.faults_service import fly_service as fly
    rows = []
    for case in CASES:
        if only and case.scenario.lstrip("./") not in only:
            continue
        rows.append(await fly(case, cfg, speedup, out))
    out: dict[str, Any] = {"speedup": speedup, "through": "pathguard run" if service else "in-process",
                           "faults": rows, "handled": sum(r["handled"] for r in rows), "total": len(rows)}
    if resource:
        res = await resource_run(cfg)
        res.pop("samples")
        out["resource"] = res
    return out


def main(args: argparse.Namespace) -> int:
    cfg = common.config_from(args)
    if args.only:
        known = {case.scenario.lstrip("./") for case in CASES}
        if unknown := sorted(set(args.only) - known):
            raise InputError("--only", "", f"unknown fault scenario {', '.join(unknown)}; "
                             f"expected some of {', '.join(sorted(known))}")
    speedup = args.speedup or (SERVICE_SPEEDUP if args.service else SPEEDUP)
    if speedup <= 0:
        raise InputError("--speedup", "", f"found {speedup!r}, expected a value > 0")
    out = asyncio.run(_run(cfg, speedup, args.only, not (args.no_resource or args.service), args.service,
                           args.out))
    if args.json:
        common.print_json(out)
    else:
        for r in out["faults"]:
            rec = "-" if r["recover_s"] is None else f"{r['recover_s']} s"
            common.say(f"{r['fault']:<30} handled {'yes' if r['handled'] else 'NO ':<4} recover {rec:<8} "
                       f"completed {'yes' if r['completed'] else 'no'}")
        if "resource" in out:
            res = out["resource"]
            common.say(f"resource: {res['readings_per_sim_s']:.0f} readings/s over {res['simulated_s']:.0f} s "
                       f"simulated, RSS growth {res['rss_growth_kib']} KiB, tasks max {res['tasks_max']}")
    return 0 if out["handled"] == out["total"] else 1
