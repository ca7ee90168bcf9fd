"""`pathguard run` start-up outcomes: a bad config, the decision table, a missing sensor, a stop
before the autopilot appears. Each runs the real command as a process."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

from pathguard.testing import NotifyListener

from .run_kit import (
    PATHGUARD,
    link_url,
    new_port,
    read_events,
    record_folders,
    sim_autopilot,
    start_run,
    stop_gracefully,
    write_config,
)

NO_SENSOR = '[lidar]\ndriver = "tfmini"\nport = "/dev/pathguard-no-such-port"\n'


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(PATHGUARD), "run", *args], capture_output=True, text=True, timeout=60, cwd=cwd)


def test_a_bad_config_exits_2_naming_the_file_and_key(tmp_path: Path) -> None:
    """A config with a bad value exits 2 with one error line naming the file, the key and the expectation."""
    config = tmp_path / "pathguard.toml"
    config.write_text("[lidar]\nrate_hz = -5\n")
    done = _run("--config", str(config), cwd=tmp_path)
    assert 2 == done.returncode
    assert str(config) in done.stderr and "lidar.rate_hz" in done.stderr and ">= 1.0" in done.stderr
    assert done.stderr.startswith("pathguard run: error: ")


def test_a_bad_config_tells_systemd_why_in_a_status_line(tmp_path: Path) -> None:
    """Under systemd the configuration error is also the last STATUS line, and no READY is sent."""
    config = tmp_path / "pathguard.toml"
    config.write_text("[autopilot]\nsystem_id = 300\n")
    with NotifyListener() as notify:
        run = start_run(tmp_path, config, link_url(new_port()), notify)
        assert 2 == run.wait(30)
        time.sleep(0.1)
        messages = notify.messages()
    assert [] == [m for m in messages if m.startswith("READY=1")]
    assert messages[-1].startswith("STATUS=configuration error: ") and "autopilot.system_id" in messages[-1]


def test_a_missing_mission_file_exits_2(tmp_path: Path) -> None:
    """A config whose [mission] file does not exist exits 2 naming that file."""
    config = write_config(tmp_path, mission=tmp_path / "nowhere.plan")
    done = _run("--config", str(config), cwd=tmp_path)
    assert 2 == done.returncode
    assert "nowhere.plan" in done.stderr


def test_print_table_prints_the_effective_32_rows_with_overrides(tmp_path: Path) -> None:
    """--print-table prints all 32 states once, an [avoidance.table] override marked, and exits 0."""
    config = tmp_path / "pathguard.toml"
    config.write_text('[avoidance.table.00111]\ndecision = "right"\naileron_deg = 20\n')
    done = _run("--config", str(config), "--print-table", cwd=tmp_path)
    assert 0 == done.returncode
    rows = done.stdout.splitlines()[2:]
    assert 32 == len(rows)
    bits = [r[6:15].replace(" ", "") for r in rows]  # the columns after the 4-wide case number
    assert 32 == len(set(bits))
    row = rows[bits.index("00111")]
    assert (["4", "right"], True) == ([row[:4].strip(), row.split()[6]], row.endswith("override"))


def test_print_table_json_lists_the_32_rows(tmp_path: Path) -> None:
    """--print-table --json gives 32 objects; the paper's case 3 is a left turn with -20 deg aileron."""
    done = _run("--print-table", "--json", cwd=tmp_path)
    rows = json.loads(done.stdout)
    assert 32 == len({r["bits"] for r in rows})
    case3 = next(r for r in rows if r["case"] == 3)
    assert ("01111", "left", -20.0) == (case3["bits"], case3["decision"], case3["aileron_deg"])


def test_sigterm_while_waiting_for_the_autopilot_exits_0_quickly(tmp_path: Path) -> None:
    """Stopped before any autopilot answers, the daemon sends STOPPING=1 and exits 0 within 5 s."""
    config = write_config(tmp_path)
    url = link_url(new_port())
    with NotifyListener() as notify:
        run = start_run(tmp_path, config, url, notify)
        try:
            notify.wait_for(f"STATUS=waiting for autopilot on {url}", 20.0)
            code, took = stop_gracefully(run, signal.SIGTERM)
        finally:
            run.kill()
        time.sleep(0.1)
        messages = notify.messages()
    assert (0, True) == (code, took < 5.0)
    assert any(m.startswith("STOPPING=1") for m in messages)
    assert [] == [m for m in messages if m.startswith("READY=1")]


def test_sigint_stops_like_sigterm_and_records_under_state_directory(tmp_path: Path) -> None:
    """SIGINT (Ctrl-C on a bench) is an orderly stop too: exit 0, and the record, under systemd's
    $STATE_DIRECTORY rather than [log] state_dir, names the signal."""
    config = write_config(tmp_path)
    url = link_url(new_port())
    state = tmp_path / "systemd-state"
    with NotifyListener() as notify:
        run = start_run(tmp_path, config, url, notify, state_directory=state)
        try:
            notify.wait_for(f"STATUS=waiting for autopilot on {url}", 20.0)
            code, _ = stop_gracefully(run, signal.SIGINT)
        finally:
            run.kill()
    records = sorted((state / "records").iterdir())
    summary = json.loads((records[-1] / "summary.json").read_text())
    assert (0, "SIGINT", []) == (code, summary["stop_reason"], record_folders(tmp_path))


def test_no_sensor_with_ready_when_lidar_fails_after_lidar_timeout(tmp_path: Path) -> None:
    """With ready_when = 'lidar' and a sensor that never answers, no READY comes and the run exits 1
    after [service] lidar_timeout_s with a STATUS saying so."""
    config = write_config(tmp_path, NO_SENSOR, service="lidar_timeout_s = 1.0")
    port = new_port()
    with NotifyListener() as notify, sim_autopilot(port):
        run = start_run(tmp_path, config, link_url(port), notify)
        try:
            code = run.wait(40)
        finally:
            run.kill()
        time.sleep(0.1)
        messages = notify.messages()
    assert 1 == code
    assert [] == [m for m in messages if m.startswith("READY=1")]
    assert messages[-1].startswith("STATUS=failed: no LIDAR readings from the tfmini driver within 1 s")
    assert "run_failed" in [e["kind"] for e in read_events(record_folders(tmp_path)[-1])]


def test_a_bench_without_a_sensor_starts_with_ready_when_link(tmp_path: Path) -> None:
    """With ready_when = 'link' READY follows the autopilot link without any LIDAR, and the watchdog pings on."""
    config = write_config(tmp_path, NO_SENSOR, ready_when="link")
    port = new_port()
    with NotifyListener() as notify, sim_autopilot(port):
        run = start_run(tmp_path, config, link_url(port), notify, watchdog_usec=1_000_000)
        try:
            t_ready, message = notify.wait_for("READY=1", 30.0)
            time.sleep(1.6)
            pings = [t for t in notify.times_of("WATCHDOG=1") if t > t_ready]
            code, _ = stop_gracefully(run)
        finally:
            run.kill()
    assert f"READY=1\nSTATUS=autopilot link up on {link_url(port)}" == message
    assert len(pings) >= 2
    assert 0 == code
