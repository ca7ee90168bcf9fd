"""`pathguard sim --autopilot URL`: a scenario flown against an autopilot in another process.

In CI the built-in simulator stands in for ArduPlane SITL: `pathguard sim-vehicle` runs alone
(no obstacles; its Home moved far from the scenario's, so placement at the autopilot's Home is
exercised), and the flight must match `pathguard sim` on the same scenario. Real ArduPlane SITL
flies the scenarios in test_scenarios_on_sitl.py.
"""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from pathguard.link.state import Home, PlaneMode
from pathguard.service.narration import narration
from pathguard.service.sim_flight import SimFlight
from pathguard.sim.autopilot import SimAutopilot
from pathguard.sim.home_world import place_scenario
from pathguard.sim.scenario import load_scenario
from pathguard.testing import slower_speedups

SPEEDUP = 20.0
CLEARANCE_TOLERANCE_M = 2.0  # closed-loop timing differs (left_turn, 3 runs: 9.0 m on both; figure6: 1.7-3.7 m)
DISTANCE_TOLERANCE = 0.03  # left_turn, 3 runs: 0.3-0.9 %
PATHGUARD = [sys.executable, "-m", "pathguard"]
AWAY_HOME = ("47.397742", "8.545594", "488.0")  # Zurich, not the scenario's CMAC Home


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def moved_home_scenario(repo: Path, tmp_path: Path, name: str) -> Path:
    """A shipped scenario with its [home] elsewhere: for the stand-in autopilot's Home and vehicle only."""
    text = (repo / f"config/scenarios/{name}.toml").read_text()
    text = (text.replace("lat_deg = -35.363261", f"lat_deg = {AWAY_HOME[0]}")
            .replace("lon_deg = 149.165230", f"lon_deg = {AWAY_HOME[1]}")
            .replace("alt_amsl_m = 584.0", f"alt_amsl_m = {AWAY_HOME[2]}"))
    assert AWAY_HOME[0] in text
    path = tmp_path / f"{name}_zurich.toml"
    path.write_text(text)
    return path


def start_flight(scenario: str, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([*PATHGUARD, "sim", "--scenario", scenario, "--out", str(out), "--json", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def flight_summary(run: subprocess.Popen, out: Path, timeout_s: float = 150.0) -> dict:
    stdout, stderr = run.communicate(timeout=timeout_s)
    (out / "stderr.log").write_text(stderr)
    assert run.returncode in (0, 1), stderr[-2000:]
    return json.loads(stdout)


def fly_side_by_side(repo: Path, tmp_path: Path, ext: Path, base: Path, speedup: float) -> tuple[dict, dict, str]:
    """The external and the built-in flight, and the URL the external one was flown on."""
    port = free_udp_port()
    scenario = moved_home_scenario(repo, tmp_path, "left_turn")
    # The two flights side by side (each mostly waits on its simulated clock).
    ext.parent.mkdir(parents=True, exist_ok=True)
    with (ext.parent / "sim_vehicle.log").open("w") as log:
        vehicle = subprocess.Popen([*PATHGUARD, "sim-vehicle", "--mavlink", f"udpout:127.0.0.1:{port}",
                                    "--speedup", str(speedup), "--scenario", str(scenario)],
                                   stdout=log, stderr=subprocess.STDOUT)
        runs = []
        try:
            runs.append(start_flight("left_turn", ext, "--autopilot", f"udpin://127.0.0.1:{port}",
                                     "--speedup", str(speedup)))
            runs.append(start_flight("left_turn", base, "--speedup", str(speedup)))
            external = flight_summary(runs[0], ext, 150.0 * SPEEDUP / speedup)
            builtin = flight_summary(runs[1], base, 150.0 * SPEEDUP / speedup)
        finally:
            for run in runs:
                if run.poll() is None:
                    run.kill()
            vehicle.terminate()
            vehicle.wait(10)
    return external, builtin, f"udpin://127.0.0.1:{port}"


def events(out: Path, kind: str) -> list[dict]:
    lines = (out / "events.jsonl").read_text().splitlines()
    return [e for e in map(json.loads, lines) if e["kind"] == kind]


@pytest.mark.timeout(900)
def test_external_autopilot_process_flies_like_the_built_in_one(repo, tmp_path):
    """Against `pathguard sim-vehicle` in its own process (Home elsewhere), left_turn flies as `pathguard sim` does.
    Flown again slower when either flight's event loop fell behind (a loaded machine: -2.0 m at 20x)."""
    for speedup in slower_speedups(SPEEDUP):
        ext, base = tmp_path / f"x{speedup:g}" / "external", tmp_path / f"x{speedup:g}" / "builtin"
        external, builtin, url = fly_side_by_side(repo, tmp_path, ext, base, speedup)
        if external["loop_lag_ms"]["fast_forward_ok"] and builtin["loop_lag_ms"]["fast_forward_ok"]:
            break
    assert (True, True) == (builtin["completed"], external["completed"])
    assert (0, 0) == (builtin["collisions"], external["collisions"])
    assert builtin["tps_visited"] == external["tps_visited"]
    assert external["reroutes"] >= 1
    first = events(ext, "reroute")[0]
    assert (events(base, "reroute")[0]["next_tp"], "left") == (first["next_tp"], first["side"])
    assert "01001" == events(base, "decision")[0]["bits"] == events(ext, "decision")[0]["bits"]
    assert abs(builtin["min_clearance_m"] - external["min_clearance_m"]) <= CLEARANCE_TOLERANCE_M
    assert abs(builtin["distance_m"] - external["distance_m"]) <= DISTANCE_TOLERANCE * builtin["distance_m"]
    assert url == external["autopilot"]
    for name in ("route.png", "events.jsonl", "summary.json"):
        assert (ext / name).stat().st_size > 0
    assert external == json.loads((ext / "summary.json").read_text())


def test_narration_names_what_the_daemon_does():
    """Obstacles, reroutes and the end of the mission become short STATUSTEXT lines; other events none."""
    assert "pathguard: obstacle head 20 m" == narration({"kind": "obstacle", "sector": "head", "range_m": 19.8})
    assert "pathguard: reroute left to TP11" == narration({"kind": "reroute", "side": "left", "next_tp": "TP11"})
    assert "pathguard: home, 11 TPs visited" == narration({"kind": "home_reached", "tps_visited": 11})
    assert "pathguard: TP1 17 m from obstacle, passing 31 m off" == narration(
        {"kind": "tp_aim_moved", "tp": "TP1", "obstacle": 1, "tp_clearance_m": 17.0, "aim_clearance_m": 31.0,
         "moved_m": 14.0})
    assert narration({"kind": "upload", "verified": True}) is None


async def test_external_mode_waits_arms_then_auto_and_tells_the_gcs(tmp_path):
    """Against an autopilot still warming up, the flight waits for Home, arms, enters AUTO and says so in STATUSTEXT."""
    port = free_udp_port()
    scenario = load_scenario("figure6")
    sim = SimAutopilot(f"udpout:127.0.0.1:{port}", scenario=place_scenario(scenario, Home(47.397742, 8.545594, 488.0)),
                       speedup=SPEEDUP, warmup_s=3.0)
    sim.start()
    try:
        async with SimFlight(scenario, out_dir=tmp_path, speedup=SPEEDUP,
                             autopilot_url=f"udpin://127.0.0.1:{port}") as flight:
            await flight.events.wait_for("mission_started", timeout=60.0)
            assert await sim.async_wait_until(lambda t: t.armed and t.mode == PlaneMode.AUTO, 10.0)
            for _ in range(100):
                if any(s.text == "pathguard: mission started" for s in sim.statustexts):
                    break
                await asyncio.sleep(0.05)
            assert "pathguard: mission started" in [s.text for s in sim.statustexts]
            assert flight.world.placed
            assert (122.0, 87.2) == (flight.world.obstacles[0].e_m, flight.world.obstacles[0].n_m)
            kinds = [e["kind"] for e in flight.events.events]
            assert ["link_up", "plan", "upload", "mission_started"] == [k for k in kinds if k in (
                "link_up", "plan", "upload", "mission_started")]
            assert flight.events.of_kind("mission_started")[0]["t_s"] >= 3.0 - 0.5  # not before Home was valid
    finally:
        await asyncio.to_thread(sim.stop)


async def test_companion_side_faults_are_injected_against_an_external_autopilot(repo, tmp_path):
    """LIDAR and worker faults live on the companion: a fault scenario against an external autopilot
    injects them (here a stale LIDAR, whose failsafe follows) and names the autopilot-side ones it skips."""
    text = (repo / "config/scenarios/faults/lidar_stale.toml").read_text()
    text += '\n[[fault]]\nkind = "mode_override"\ntrigger = "mission_start"\ndelay_s = 500.0\nmode = "FBWA"\n'
    path = tmp_path / "stale_external.toml"
    path.write_text(text)
    port = free_udp_port()
    sim = SimAutopilot(f"udpout:127.0.0.1:{port}", scenario=load_scenario(path), speedup=SPEEDUP, warmup_s=0.5)
    sim.start()
    try:
        async with SimFlight(path, out_dir=tmp_path, speedup=SPEEDUP,
                             autopilot_url=f"udpin://127.0.0.1:{port}") as flight:
            injected = await flight.events.wait_for("fault_injected", timeout=60.0)
            failsafe = await flight.events.wait_for("failsafe", timeout=30.0)
            assert "lidar_stale" == injected["fault"]
            assert injected["sim_t_s"] <= failsafe["sim_t_s"] <= injected["sim_t_s"] + injected["duration_s"]
            assert [["mode_override"]] == [e["kinds"] for e in flight.events.of_kind("faults_skipped")]
    finally:
        await asyncio.to_thread(sim.stop)


async def test_wind_cannot_be_set_on_an_autopilot_that_is_not_sitl_and_that_is_said():
    """Against the built-in autopilot (no SIM_* parameters) the scenario's aircraft is set and read back,
    and its wind is named as not set, with the reason."""
    from dataclasses import replace

    from pathguard.configuration import AutopilotConfig, MissionConfig
    from pathguard.link import Vehicle
    from pathguard.sim.autopilot_setup import apply_scenario

    base = load_scenario("no_obstacle")
    scenario = replace(base, wind=replace(base.wind, speed_m_s=3.0), vehicle=replace(base.vehicle, cruise_m_s=12.0))
    port = free_udp_port()
    sim = SimAutopilot(f"udpout:127.0.0.1:{port}", speedup=SPEEDUP, warmup_s=0.5)
    sim.start()
    vehicle = Vehicle(AutopilotConfig(url=f"udpin://127.0.0.1:{port}"), MissionConfig())
    try:
        await vehicle.connect()
        report = await apply_scenario(vehicle, scenario)
        assert (False, ["wind"]) == (report.sitl, list(report.failed))
        assert "not ArduPilot SITL" in report.failed["wind"]
        assert 12.0 == report.set["AIRSPEED_CRUISE"] == sim.params["AIRSPEED_CRUISE"]
    finally:
        await vehicle.close()
        await asyncio.to_thread(sim.stop)
