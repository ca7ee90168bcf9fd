"""The unit file: its contract, `systemd-analyze verify` and `security` (when systemd is here), sysusers/tmpfiles,
and numpy + MAVSDK under MemoryDenyWriteExecute's seccomp rules."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pathguard.service import install
from pathguard.service.install import install_service, render_unit

PATHGUARD = Path(sys.executable).parent / "pathguard"
MAX_EXPOSURE = 1.6  # 1.5 before setpriority was allowed back (0.2 of @resources: the worker lowers its priority)
needs_analyze = pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")


def _service_section(text: str) -> dict[str, list[str]]:
    keys: dict[str, list[str]] = {}
    section = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            section = line
        elif section == "[Service]":
            key, _, value = line.partition("=")
            keys.setdefault(key, []).append(value)
    return keys


def _rendered(tmp_path: Path) -> Path:
    # verify needs ExecStart= to name an existing executable.
    unit = tmp_path / "pathguard.service"
    unit.write_text(render_unit(PATHGUARD))
    return unit


def test_unit_declares_the_service_contract() -> None:
    """The unit is Type=notify with a watchdog, no restart loop on exit 2, and the sandbox the board needs."""
    s = _service_section(install.UNIT_TEMPLATE.read_text())
    single = {k: v[-1] for k, v in s.items()}
    assert {"Type": "notify", "NotifyAccess": "main", "WatchdogSec": "5s", "Restart": "on-failure",
            "RestartPreventExitStatus": "2", "User": "pathguard", "Group": "pathguard",
            "SupplementaryGroups": "dialout i2c", "ConfigurationDirectory": "pathguard",
            "StateDirectory": "pathguard", "ProtectSystem": "strict", "CapabilityBoundingSet": "",
            "UMask": "0077", "DevicePolicy": "closed", "KillSignal": "SIGTERM", "TimeoutStopSec": "10",
            "ExecReload": "/bin/kill -HUP $MAINPID"} == {k: single.get(k) for k in (
                "Type", "NotifyAccess", "WatchdogSec", "Restart", "RestartPreventExitStatus", "User", "Group",
                "SupplementaryGroups", "ConfigurationDirectory", "StateDirectory", "ProtectSystem",
                "CapabilityBoundingSet", "UMask", "DevicePolicy", "KillSignal", "TimeoutStopSec", "ExecReload")}
    assert ["char-ttyAMA rw", "char-ttyS rw", "char-ttyUSB rw", "char-ttyACM rw", "char-i2c rw"] == s["DeviceAllow"]
    # Both would cut the daemon off its UARTs and I2C bus.
    assert (None, None) == (single.get("PrivateDevices"), single.get("PrivateUsers"))


@needs_analyze
def test_systemd_analyze_verify_is_clean(tmp_path: Path) -> None:
    """`systemd-analyze verify` accepts the installed unit without a single message."""
    proc = subprocess.run(["systemd-analyze", "verify", str(_rendered(tmp_path))],
                          capture_output=True, text=True, timeout=60)
    assert (0, "", "") == (proc.returncode, proc.stdout.strip(), proc.stderr.strip())


@needs_analyze
def test_systemd_analyze_security_exposure_is_ok(tmp_path: Path) -> None:
    """`systemd-analyze security --offline=yes` rates the unit's exposure at most 1.6 (OK)."""
    proc = subprocess.run(["systemd-analyze", "security", "--offline=yes", str(_rendered(tmp_path))],
                          capture_output=True, text=True, timeout=60)
    match = re.search(r"Overall exposure level for pathguard\.service: (\d+\.\d+) (\w+)", proc.stdout)
    assert match, proc.stdout + proc.stderr
    exposure, verdict = float(match.group(1)), match.group(2)
    assert ("OK", True) == (verdict, exposure <= MAX_EXPOSURE), proc.stdout


@pytest.mark.skipif(shutil.which("systemd-sysusers") is None or shutil.which("systemd-tmpfiles") is None
                    or os.geteuid() != 0, reason="needs systemd-sysusers, systemd-tmpfiles and root (chown)")
def test_sysusers_and_tmpfiles_create_the_user_and_owned_directories(tmp_path: Path) -> None:
    """Applied to an installed prefix, the snippets create pathguard, dialout and i2c, and state dirs it owns."""
    install_service(tmp_path, executable=str(PATHGUARD))
    for cmd in (["systemd-sysusers", f"--root={tmp_path}"], ["systemd-tmpfiles", f"--root={tmp_path}", "--create"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert 0 == proc.returncode, proc.stderr
    passwd = {ln.split(":")[0]: ln.split(":") for ln in (tmp_path / "etc/passwd").read_text().splitlines()}
    groups = {ln.split(":")[0] for ln in (tmp_path / "etc/group").read_text().splitlines()}
    assert {"pathguard", "dialout", "i2c"} <= groups
    uid, shell = int(passwd["pathguard"][2]), passwd["pathguard"][6]
    st = (tmp_path / "var/lib/pathguard/records").stat()
    assert ("/usr/sbin/nologin", uid, 0o750) == (shell, st.st_uid, st.st_mode & 0o777)


def test_numpy_and_mavsdk_work_under_memory_deny_write_execute() -> None:
    """With systemd's MemoryDenyWriteExecute seccomp rules, numpy, ctypes callbacks and MAVSDK discovery still work."""
    probe = Path(__file__).with_name("mdwe_probe.py")
    proc = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, timeout=60)
    if proc.returncode == 3:
        pytest.skip("libseccomp not available")
    assert 0 == proc.returncode, proc.stderr
    result = json.loads(next(ln for ln in proc.stdout.splitlines() if ln.startswith("{")))
    assert {"wx_mmap_errno": 1, "numpy": 1.5, "ctypes_callback": 42, "mavsdk_autopilot_found": True} == result


def _filter_denies(unit_text: str, group_members: dict[str, set[str]]) -> set[str]:
    """System calls among ``group_members``' groups that the unit's SystemCallFilter= lines deny,
    as systemd merges them: the first line sets allow-list mode, later `~` lines remove, later
    plain lines add back."""
    denied: set[str] = set()
    for value in _service_section(unit_text).get("SystemCallFilter", []):
        invert = value.startswith("~")
        names: set[str] = set()
        for word in value.lstrip("~").split():
            names |= group_members.get(word, {word} if not word.startswith("@") else set())
        denied = denied | names if invert else denied - names
    return denied


def _group(name: str) -> set[str]:
    proc = subprocess.run(["systemd-analyze", "syscall-filter", name], capture_output=True, text=True, timeout=30)
    return {ln.strip() for ln in proc.stdout.splitlines()[1:] if ln.strip() and not ln.strip().startswith("#")}


@needs_analyze
@pytest.mark.parametrize("unit", ["shipped", "setpriority denied"])
def test_the_planner_worker_is_niced_under_the_units_system_call_filter(tmp_path: Path, unit: str) -> None:
    """The worker runs under seccomp rules that deny what the unit's SystemCallFilter denies of
    @privileged and @resources (EPERM, as SystemCallErrorNumber=): with the shipped unit it is
    niced WORKER_NICE below the daemon; with setpriority denied it is not, and says why."""
    from pathguard.planning.worker import WORKER_NICE

    text = render_unit(PATHGUARD)
    if unit != "shipped":
        text = text.replace("SystemCallFilter=setpriority\n", "")
    denied = _filter_denies(text, {g: _group(g) for g in ("@privileged", "@resources")})
    assert ("setpriority" in denied) == (unit != "shipped")
    probe = Path(__file__).with_name("resources_probe.py")
    proc = subprocess.run([sys.executable, str(probe), json.dumps(sorted(denied))], capture_output=True, text=True,
                          timeout=90)
    if proc.returncode == 3:
        pytest.skip("libseccomp not available")
    assert 0 == proc.returncode, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    if unit == "shipped":
        assert (min(19, got["daemon_nice"] + WORKER_NICE), None) == (got["worker_nice"], got["nice_error"])
    else:
        assert got["daemon_nice"] == got["worker_nice"]
        assert "setpriority" in got["nice_error"]
