"""sd_notify over real AF_UNIX datagram sockets, and the event-loop watchdog task."""

from __future__ import annotations

import asyncio
import os
import shutil
import subprocess
import time

import pytest
from structlog.testing import capture_logs

from pathguard.service.sd_notify import Notifier, socket_address, watchdog_task, watchdog_timeout_s
from pathguard.testing import NotifyListener


def test_messages_are_exact(notify_socket: NotifyListener) -> None:
    """Each call sends exactly one datagram with the documented KEY=value lines."""
    n = Notifier.from_env({"NOTIFY_SOCKET": notify_socket.env_value})
    sent = [n.ready(), n.status("waiting for autopilot on serial:///dev/ttyAMA0"), n.watchdog(),
            n.ready("flying mission, 7/12 TPs, lidar 498 Hz"), n.stopping(), n.extend_timeout(2.5)]
    n.close()
    assert [True] * 6 == sent
    assert ["READY=1",
            "STATUS=waiting for autopilot on serial:///dev/ttyAMA0",
            "WATCHDOG=1",
            "READY=1\nSTATUS=flying mission, 7/12 TPs, lidar 498 Hz",
            "STOPPING=1",
            "EXTEND_TIMEOUT_USEC=2500000"] == notify_socket.wait_count(6)


def test_reloading_carries_the_monotonic_clock(notify_socket: NotifyListener) -> None:
    """RELOADING=1 comes with MONOTONIC_USEC taken from CLOCK_MONOTONIC at the call."""
    n = Notifier.from_env({"NOTIFY_SOCKET": notify_socket.env_value})
    before = time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000
    n.reloading()
    after = time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000
    (message,) = notify_socket.wait_count(1)
    first, second = message.split("\n")
    key, usec = second.split("=")
    assert ("RELOADING=1", "MONOTONIC_USEC") == (first, key)
    assert before <= int(usec) <= after


def test_status_text_stays_on_one_line(path_socket: NotifyListener) -> None:
    """A newline in a status text cannot inject a second assignment into the datagram."""
    n = Notifier.from_env({"NOTIFY_SOCKET": path_socket.env_value})
    n.status("lidar lost\nREADY=1")
    assert ["STATUS=lidar lost READY=1"] == path_socket.wait_count(1)


def test_without_notify_socket_every_call_is_a_no_op() -> None:
    """Outside systemd the notifier is disabled and sends nothing."""
    n = Notifier.from_env({})
    assert (False, False, False, None) == (n.enabled, n.ready(), n.watchdog(), n.watchdog_interval_s())


def test_a_send_failure_is_logged_not_raised(tmp_path) -> None:
    """A socket that is gone makes the call return False and log sd_notify_failed."""
    n = Notifier.from_env({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    with capture_logs() as logs:
        results = [n.ready(), n.watchdog()]
    assert [False, False] == results
    assert ["sd_notify_failed", "sd_notify_failed"] == [e["event"] for e in logs]
    assert ["warning", "debug"] == [e["log_level"] for e in logs]


def test_socket_addresses() -> None:
    """'@name' maps to the abstract namespace, '/path' to itself, other transports to None."""
    assert ["\0pg", "/run/systemd/notify", None] == [
        socket_address("@pg"), socket_address("/run/systemd/notify"), socket_address("vsock:2:1")]


@pytest.mark.parametrize(("env", "expected"), [
    ({"WATCHDOG_USEC": "5000000"}, 5.0),
    ({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "4242"}, 5.0),
    ({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "4243"}, None),
    ({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "x"}, None),
    ({"WATCHDOG_USEC": "0"}, None),
    ({"WATCHDOG_USEC": "five"}, None),
    ({}, None),
])
def test_watchdog_timeout_parsing(env: dict[str, str], expected: float | None) -> None:
    """WATCHDOG_USEC gives the timeout only when WATCHDOG_PID is absent or names this process."""
    assert expected == watchdog_timeout_s(env, pid=4242)


def test_watchdog_interval_is_half_the_timeout() -> None:
    """The ping interval is half of WATCHDOG_USEC, checked against this process's pid."""
    n = Notifier.from_env({"NOTIFY_SOCKET": "@x", "WATCHDOG_USEC": "5000000", "WATCHDOG_PID": str(os.getpid())})
    assert (5.0, 2.5) == (n.watchdog_s, n.watchdog_interval_s())


def test_unset_removes_the_variables_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """from_env(unset=True) keeps the settings but hides them from child processes."""
    monkeypatch.setenv("NOTIFY_SOCKET", "@pg-unset")
    monkeypatch.setenv("WATCHDOG_USEC", "4000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    n = Notifier.from_env(unset=True)
    assert ("\0pg-unset", 2.0) == (n.address, n.watchdog_interval_s())
    assert [None, None, None] == [os.environ.get(k) for k in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")]


INTERVAL = 0.05


async def test_watchdog_pings_while_healthy(notify_socket: NotifyListener) -> None:
    """A healthy loop sends WATCHDOG=1 once per interval and nothing else."""
    n = Notifier.from_env({"NOTIFY_SOCKET": notify_socket.env_value})
    task = asyncio.create_task(watchdog_task(n, lambda: True, INTERVAL))
    await asyncio.sleep(0.5)
    task.cancel()
    messages = notify_socket.wait_count(1)
    assert {"WATCHDOG=1"} == set(messages)
    assert 4 <= len(messages) <= 11  # 10 due; generous for a shared machine


async def test_watchdog_stops_while_unhealthy(path_socket: NotifyListener) -> None:
    """No ping is sent while healthy() is false, and pinging resumes when it is true again."""
    n = Notifier.from_env({"NOTIFY_SOCKET": path_socket.env_value})
    state = {"ok": True}
    task = asyncio.create_task(watchdog_task(n, lambda: state["ok"], INTERVAL))
    await asyncio.sleep(0.2)
    state["ok"] = False
    t_off = time.monotonic()
    with capture_logs() as logs:
        await asyncio.sleep(0.4)
    state["ok"] = True
    t_on = time.monotonic()
    await asyncio.sleep(0.3)
    task.cancel()
    stamps = [t for t, _ in path_socket.stamped()]
    assert [] == [t for t in stamps if t_off + 0.02 < t < t_on]
    assert len([t for t in stamps if t < t_off]) >= 2
    assert len([t for t in stamps if t > t_on]) >= 2
    assert [("watchdog_skipped", "unhealthy")] == [(e["event"], e.get("reason")) for e in logs]


async def test_watchdog_skips_the_ping_after_a_stalled_loop(path_socket: NotifyListener) -> None:
    """A loop blocked for longer than the interval gets no catch-up ping when it wakes."""
    n = Notifier.from_env({"NOTIFY_SOCKET": path_socket.env_value})
    task = asyncio.create_task(watchdog_task(n, lambda: True, INTERVAL))
    await asyncio.sleep(0.2)
    with capture_logs() as logs:
        t_block = time.monotonic()
        time.sleep(0.4)  # blocks the event loop on purpose
        t_unblock = time.monotonic()
        await asyncio.sleep(0.3)
    task.cancel()
    stamps = [t for t, _ in path_socket.stamped()]
    after = [t for t in stamps if t > t_block + 0.02]
    assert after, "pinging resumed after the stall"
    # Without the skip the late wake-up would ping at once, at t_unblock.
    assert after[0] >= t_unblock + 0.8 * INTERVAL
    assert "loop_stalled" == next(e["reason"] for e in logs if e["event"] == "watchdog_skipped")


async def test_watchdog_task_returns_without_a_watchdog(path_socket: NotifyListener) -> None:
    """With no interval (WatchdogSec unset) the task ends at once and sends nothing."""
    n = Notifier.from_env({"NOTIFY_SOCKET": path_socket.env_value})
    await asyncio.wait_for(watchdog_task(n, lambda: True, None), timeout=1.0)
    await asyncio.sleep(0.05)
    assert [] == path_socket.messages()


@pytest.mark.skipif(shutil.which("systemd-notify") is None, reason="systemd-notify not installed")
def test_datagrams_match_systemds_own_client(path_socket: NotifyListener) -> None:
    """READY/STATUS and WATCHDOG datagrams are byte for byte what systemd-notify sends."""
    env = {**os.environ, "NOTIFY_SOCKET": path_socket.env_value}
    for args in (["--ready", "--status=flying mission, 7/12 TPs"], ["WATCHDOG=1"]):
        subprocess.run(["systemd-notify", "--no-block", *args], env=env, check=True, timeout=10)
    theirs = path_socket.wait_count(2)
    n = Notifier.from_env({"NOTIFY_SOCKET": path_socket.env_value})
    n.ready("flying mission, 7/12 TPs")
    n.watchdog()
    assert theirs == path_socket.wait_count(4)[2:]
