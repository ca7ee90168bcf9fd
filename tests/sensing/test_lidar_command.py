"""`pathguard lidar` as a real process reading an emulated sensor on a pty."""

from __future__ import annotations

import json
import subprocess
import sys

from pathguard.sim.emulators import Pty, SF45BEmulator, TFminiEmulator


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pathguard", "lidar", *args], capture_output=True, text=True,
                          timeout=60)


def test_lidar_json_reports_rate_validity_errors_and_sectors() -> None:
    """With --json the command prints one object with readings_per_s, valid_ratio, errors and sectors."""
    pty = Pty.open()
    emu = TFminiEmulator(pty.master, rate_hz=500, distance_cm=lambda k: 850)
    emu.start()
    try:
        proc = run_cli("--driver", "tfmini", "--port", pty.path, "--seconds", "1.0", "--json")
    finally:
        emu.stop()
        pty.close()
    assert 0 == proc.returncode, proc.stderr
    out = json.loads(proc.stdout)
    assert {"readings_per_s", "valid_ratio", "errors", "sectors"} <= set(out)
    assert 300 < out["readings_per_s"] < 700
    assert 1.0 == out["valid_ratio"]
    assert {"head", "up", "down", "left", "right"} == set(out["sectors"])
    assert {8.5} == {v for v in out["sectors"].values() if v is not None}


def test_lidar_text_output_for_sf45b() -> None:
    """The human-readable report names the rate, the errors and each sector's range."""
    pty = Pty.open()
    emu = SF45BEmulator(pty.master, distance_cm=lambda k: 1200, sweep_deg=50.0)
    emu.start()
    try:
        proc = run_cli("--driver", "sf45b", "--port", pty.path, "--seconds", "1.0")
    finally:
        emu.stop()
        pty.close()
    assert 0 == proc.returncode, proc.stderr
    assert "readings/s" in proc.stdout
    assert "head  12.00 m BLOCKED" in proc.stdout
    assert "up    no return (no valid reading)" in proc.stdout


def test_lidar_missing_port_reports_disconnected() -> None:
    """A port that does not exist gives zero readings, connected false and port_missing errors."""
    proc = run_cli("--driver", "tfmini", "--port", "/nonexistent/ttyUSB9", "--seconds", "0.3", "--json")
    out = json.loads(proc.stdout)
    assert (0, False, 0) == (proc.returncode, out["connected"], out["readings"])
    assert out["errors"]["port_missing"] >= 1


def test_lidar_sim_reads_the_simulated_sensor() -> None:
    """--driver sim reads the simulated LIDAR at its 500 readings/s over an empty world: all clear."""
    proc = run_cli("--driver", "sim", "--seconds", "1.0", "--json")
    out = json.loads(proc.stdout)
    assert 0 == proc.returncode, proc.stderr
    assert 400 <= out["readings_per_s"] <= 600
    assert {"head", "up", "down", "left", "right"} == set(out["sectors"])
    assert not any(out["blocked"].values())
