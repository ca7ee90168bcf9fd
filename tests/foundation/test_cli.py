"""The command-line frame: subcommands, exit codes, logging."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from pathguard.cli import main
from pathguard.commands import COMMANDS


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pathguard", *args], capture_output=True, text=True, timeout=120)


def test_help_lists_every_subcommand():
    """`pathguard --help` names every subcommand the issues promise."""
    out = run_cli("--help")
    assert 0 == out.returncode
    for name in ("run", "sim", "sim-vehicle", "plan", "upload", "lidar", "bench", "check-config"):
        assert name in out.stdout


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_subcommand_has_help(name, capsys):
    """Every subcommand answers --help with exit 0."""
    with pytest.raises(SystemExit) as info:
        main([name, "--help"])
    assert 0 == info.value.code
    assert "usage: pathguard" in capsys.readouterr().out


def test_check_config_ok_prints_effective_config(repo):
    """check-config on the shipped file exits 0 and prints every section."""
    out = run_cli("check-config", str(repo / "config" / "pathguard.toml"))
    assert 0 == out.returncode
    for section in ("[autopilot]", "[mission]", "[lidar]", "[lidar.sectors.head]", "[avoidance]", "[planner]", "[log]"):
        assert section in out.stdout


def test_check_config_json(repo):
    """check-config --json prints one object with every section."""
    out = run_cli("check-config", "--json", str(repo / "config" / "pathguard.toml"))
    doc = json.loads(out.stdout)
    assert 500.0 == doc["lidar"]["rate_hz"]


def test_check_config_says_what_speed_the_sensor_allows(tmp_path):
    """The paper's 10 m/s aircraft is safe with a 40 m LIDAR; SITL's 22 m/s plane is flown at 11.1 m/s, where
    stall prevention leaves it more bank than at its 10 m/s minimum, and a wall met square on is passed by 2 m (its
    loiter settles on 27 m where 17.7 m is asked); a shorter sensor cannot protect it."""
    out = run_cli("check-config", "--json")
    plan = json.loads(out.stdout)["speed_plan"]
    assert (None, True) == (plan["target_m_s"], plan["protected"])
    fast = tmp_path / "fast.toml"
    fast.write_text("[aircraft]\nairspeed_m_s = 22.0\nairspeed_min_m_s = 10.0\nbank_limit_deg = 65.0\n"
                    "navl1_period_s = 15.0\n")
    text = run_cli("check-config", str(fast)).stdout
    assert ("at 22 m/s with 65 deg bank and NAVL1_PERIOD 15 s (turns of 35 m) a head-on obstacle needs 67 m to "
            "pass by 15 m; the sensor gives 38 m: flying at 11.1 m/s; a wall met square on needs 51 m at 11.1 m/s: "
            "passed by 2 m") in text
    short = tmp_path / "short.toml"
    short.write_text(fast.read_text() + "[lidar]\nmax_range_m = 34.0\n")
    assert ("the sensor gives 32.3 m: even 11 m/s, the speed of its shortest turn, needs 38 m; flying at it"
            in run_cli("check-config", str(short)).stdout)
    roomy = tmp_path / "roomy.toml"
    roomy.write_text(fast.read_text() + "[lidar]\nmax_range_m = 55.0\n")
    plan = json.loads(run_cli("check-config", "--json", str(roomy)).stdout)["speed_plan"]
    assert plan["protected"] and 10.0 < plan["target_m_s"] < 22.0
    # sized for a tower, the speed a longer sensor allows still leaves a wall met square on less room
    assert plan["wall_needs_m"] > 0.95 * 55.0 and plan["wall_clearance_m"] < 15.0, plan


def test_check_config_error_exits_2_with_message(tmp_path):
    """A bad config exits 2 and the error names file and key, with no traceback."""
    path = tmp_path / "bad.toml"
    path.write_text("[lidar]\nrate_hz = 'x'\n")
    out = run_cli("check-config", str(path))
    assert 2 == out.returncode
    assert f"{path}: lidar.rate_hz: found 'x', expected a number" in out.stderr
    assert "Traceback" not in out.stderr


def test_usage_error_exits_2():
    """An unknown subcommand or flag is a usage error, exit 2."""
    assert 2 == run_cli("fly-to-the-moon").returncode
    assert 2 == run_cli("check-config", "--no-such-flag").returncode


def test_logs_are_json_lines_when_not_a_tty(capsys):
    """Log events are JSON lines with stable keys when the stream is not a terminal."""
    import io

    from pathguard.logs import configure_logging, get_logger

    stream = io.StringIO()
    configure_logging("info", stream=stream)
    get_logger("test").info("mission_uploaded", items=14, ms=83.2)
    get_logger("test").debug("not_shown")
    lines = stream.getvalue().splitlines()
    assert 1 == len(lines)
    event = json.loads(lines[0])
    expected = {"event": "mission_uploaded", "items": 14, "ms": 83.2, "level": "info", "component": "test"}
    assert expected == {k: event[k] for k in expected}
