"""The log lines a pilot reads at the default level: what pathguard saw, decided and changed.

Everything else at info (each MAVLink item reached, each upload, the planner's bookkeeping) is for
the record and the journal, not for a person watching a flight: it goes at ``--log-level debug``.
"""

from __future__ import annotations

from typing import Any

PAYLOAD_KEYS = ("timestamp", "level", "event", "component")


def _m(value: Any) -> str:
    return f"{value:.1f} m" if isinstance(value, int | float) else "-"


def pilot_line(e: dict[str, Any]) -> str | None:
    """The short line for a log event, or None when a pilot need not see it."""
    match e.get("event"):
        case "obstacle":
            return f"obstacle {e.get('sector')} {_m(e.get('range_m'))}"
        case "decision":
            return (f"decision: Table 1 case {e.get('case')} ({e.get('bits')}) -> {e.get('decision')}, "
                    f"head {_m(e.get('head_range_m'))}")
        case "reroute":
            return f"reroute {e.get('side')} to {e.get('next_tp')}"
        case "climb":
            return f"climb {_m(e.get('gain_m'))}"
        case "tp_aim_moved":
            return (f"{e.get('tp')} lies {_m(e.get('tp_clearance_m'))} from obstacle {e.get('obstacle')}: "
                    f"flown to a point {_m(e.get('aim_clearance_m'))} from it, {_m(e.get('moved_m'))} off the TP")
        case "sga_active":
            return "replanned route active"
        case "replan":
            return f"replan ready in {e.get('ms')} ms, {_m(e.get('length_m'))}"
        case "upload_retry":
            return f"upload of the {e.get('source')} route failed: retrying"
        case "upload_failed_loiter":
            return f"upload of the {e.get('source')} route failed: LOITER, will resume at item {e.get('resume_seq')}"
        case "reroute_failed" | "reflex_failed" | "worker_failed":
            return f"{e['event'].replace('_', ' ')}: {e.get('error')}"
        case "failsafe":
            return f"FAILSAFE {e.get('cause')}: {str(e.get('action')).replace('_', ' ')}"
        case "failsafe_cleared":
            return f"failsafe cleared ({e.get('cause')})"
        case "mode":
            return None if e.get("by") == "pathguard" else f"mode {e.get('mode')} (not set by pathguard)"
        case "stand_down":
            return f"pilot has control ({e.get('mode')}): standing by"
        case "resume":
            return f"resuming ({e.get('reason')})"
        case "tp_reached":
            return f"TP {e.get('tp')} reached, {e.get('remaining')} to go"
        case "home_reached":
            return f"home: {e.get('tps_visited')} TPs visited"
        case "mission_started":
            return f"mission started ({e.get('items')} items)"
        case "adopted":
            return f"flight in progress adopted ({e.get('how')}, {e.get('mode')}, item {e.get('mission_current')})"
        case "speed_plan":
            return str(e.get("text"))
        case "speed_limit":
            return f"airspeed limited to {e.get('airspeed_m_s')} m/s"
        case "link_lost":
            return "autopilot link LOST"
        case "link_restored":
            return "autopilot link restored"
        case "collision":
            return f"COLLISION at e {e.get('e_m')} n {e.get('n_m')} alt {e.get('alt_m')}"
        case "autopilot_statustext":
            severity = e.get("severity")
            return f"autopilot: {e.get('text')}" if isinstance(severity, int) and severity <= 4 else None
    return None
