"""The fault matrix through the service itself (`pathguard bench faults --service`): `pathguard run` as
a child process beside the built-in autopilot, the autopilot's fault injected by the bench on the run's
own events, the companion's by the run's process, and the row judged on the run's record."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from .run_kit import PATHGUARD, read_events


@pytest.mark.timeout(300)
def test_a_failed_upload_that_loiters_is_handled_by_pathguard_run(tmp_path: Path) -> None:
    """upload_loiter: a LIDAR outage (injected inside the run) raises the route, and every upload of it is
    NACKed by the autopilot (injected by the bench) while in AUTO: the link switches to LOITER, which the
    run knows as its own (no stand-down); the route is uploaded again, AUTO resumes and the flight ends."""
    proc = subprocess.run([str(PATHGUARD), "bench", "faults", "--service", "--only", "upload_loiter",
                           "--out", str(tmp_path), "--json"], capture_output=True, text=True, timeout=280)
    assert 0 == proc.returncode, proc.stderr[-4000:]
    out = json.loads(proc.stdout)
    assert "pathguard run" == out["through"] and 1 == out["total"] == out["handled"], out
    row = out["faults"][0]
    assert row["completed"] and 0 == row["exit_code"] and 0 == row["collisions"], row
    assert "plan_active" == row["recovered_by"] and row["recover_s"] > 0, row

    (folder,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    (record,) = sorted((folder / "state" / "records").iterdir())
    events = read_events(record)
    summary = json.loads((record / "summary.json").read_text())
    kinds = [e["kind"] for e in events]
    # The LIDAR fault was injected by the run's own process, timed on the autopilot's clock (10x wall).
    injected = [e for e in events if e["kind"] == "fault_injected"]
    assert ["lidar_stale"] == [e["fault"] for e in injected]
    assert 8.0 < injected[0]["autopilot_rate"] < 12.0, injected
    assert 1 == summary["failsafes"] and "failsafe_cleared" in kinds
    # The autopilot's NACKs reached the run: failed uploads, its own LOITER, and AUTO again after it.
    assert any(e["kind"] == "upload" and not e["verified"] for e in events)
    assert "upload_failed_loiter" in kinds and "stand_down" not in kinds
    modes = [e["mode"] for e in events if e["kind"] == "mode"]
    assert "AUTO" in modes[modes.index("LOITER"):], modes
    after = kinds.index("upload_failed_loiter")
    assert any(e["kind"] == "plan_active" and e["retried"] for e in events[after:])
    assert "home_reached" in kinds and len(summary["tps_visited"]) == summary["tps_planned"]
