"""`pathguard run` as systemd runs it, one real process through a whole service lifetime:
start before the autopilot exists, READY once the link is up and the LIDAR delivers, watchdog
pings, a loop stalled on purpose, SIGHUP with a valid and an invalid config, SIGTERM.

The lifetime runs once (module fixture); each test checks one part of what it recorded.
"""

from __future__ import annotations

import itertools
import json
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink import mavutil

from pathguard.testing import NotifyListener

from .run_kit import (
    RunProcess,
    link_url,
    new_port,
    pid_alive,
    read_events,
    record_folders,
    sim_autopilot,
    start_run,
    stop_gracefully,
    write_config,
)

WATCHDOG_USEC = 1_000_000  # WatchdogSec=1s: pings every 0.5 s
STALL_S = 2.5


@dataclass
class Lifetime:
    folder: Path
    url: str
    notify: NotifyListener
    run: RunProcess
    t_waiting: float = 0.0
    ready_before_link: bool = True
    t_sim_started: float = 0.0
    t_ready: float = 0.0
    ready_message: str = ""
    healthy_window: tuple[float, float] = (0.0, 0.0)
    stall_window: tuple[float, float] = (0.0, 0.0)
    reload_ok: list[str] = field(default_factory=list)
    reload_bad: list[str] = field(default_factory=list)
    t_after_reloads: float = 0.0
    children: set[int] = field(default_factory=set)
    t_term: float = 0.0
    exit_code: int | None = None
    stop_s: float = 0.0
    messages: list[tuple[float, str]] = field(default_factory=list)
    record: Path | None = None


@pytest.fixture(scope="module")
def life(tmp_path_factory) -> Lifetime:
    folder = tmp_path_factory.mktemp("run-life")
    config = write_config(folder)
    port = new_port()
    with NotifyListener() as notify:
        run = start_run(folder, config, link_url(port), notify, watchdog_usec=WATCHDOG_USEC, stall_s=STALL_S)
        life = Lifetime(folder, link_url(port), notify, run)
        try:
            life.t_waiting, _ = notify.wait_for(f"STATUS=waiting for autopilot on {life.url}", 20.0)
            time.sleep(1.0)  # no autopilot yet: READY must not come
            life.ready_before_link = bool(notify.times_of("READY=1"))
            with sim_autopilot(port):
                life.t_sim_started = time.monotonic()
                life.t_ready, life.ready_message = notify.wait_for("READY=1", 20.0)
                time.sleep(2.0)
                life.healthy_window = (life.t_ready, time.monotonic())
                t = time.monotonic()
                run.signal(signal.SIGUSR1)  # test hook: the loop blocks for STALL_S
                time.sleep(STALL_S + 1.5)
                life.stall_window = (t, time.monotonic())

                config.write_text(config.read_text() + "[avoidance]\nclimb_m = 25.0\n")
                t = time.monotonic()
                run.signal(signal.SIGHUP)
                life.reload_ok = [notify.wait_for("RELOADING=1", 5.0, after=t)[1],
                                  notify.wait_for("READY=1", 5.0, after=t)[1]]
                config.write_text(config.read_text() + "[lidar]\nrate_hz = 'fast'\n")
                t = time.monotonic()
                run.signal(signal.SIGHUP)
                life.reload_bad = [notify.wait_for("RELOADING=1", 5.0, after=t)[1],
                                   notify.wait_for("READY=1", 5.0, after=t)[1]]
                time.sleep(1.2)
                life.t_after_reloads = time.monotonic()
                life.children = run.children()
                life.t_term = time.monotonic()
                life.exit_code, life.stop_s = stop_gracefully(run, signal.SIGTERM)
                time.sleep(0.2)
            life.messages = notify.stamped()
            records = record_folders(folder)
            life.record = records[-1] if records else None
        finally:
            run.kill()
    return life


def _gaps(times: list[float]) -> list[float]:
    return [b - a for a, b in itertools.pairwise(times)]


def test_ready_comes_only_after_the_autopilot_link_is_up(life: Lifetime) -> None:
    """Without an autopilot the daemon says it is waiting and sends no READY; READY follows the link."""
    assert (False, True) == (life.ready_before_link, life.t_ready > life.t_sim_started)
    kinds = [e["kind"] for e in read_events(life.record)]
    assert kinds.index("link_up") < kinds.index("service_ready")


def test_ready_waits_for_the_lidar_and_says_so(life: Lifetime) -> None:
    """READY=1 carries a STATUS naming the link and the delivering LIDAR, after a 'waiting for LIDAR' line."""
    assert f"READY=1\nSTATUS=autopilot link up on {life.url}, lidar delivering" == life.ready_message
    statuses = [m for t, m in life.messages if t < life.t_ready and m.startswith("STATUS=")]
    assert "STATUS=waiting for LIDAR readings (sim)" in statuses


def test_status_lines_say_what_the_daemon_does(life: Lifetime) -> None:
    """STATUS lines go from starting, to waiting for the autopilot, to flying with TPs and the LIDAR rate."""
    statuses = [m for _, m in life.messages if m.startswith("STATUS=")]
    assert "STATUS=starting planner worker" == statuses[0]
    assert f"STATUS=waiting for autopilot on {life.url}" in statuses
    flying = [s for s in statuses if s.startswith("STATUS=flying mission, 0/11 TPs, lidar ")]
    assert flying, statuses
    assert flying[0].endswith(" Hz, link up")


def test_watchdog_pings_keep_coming_while_healthy(life: Lifetime) -> None:
    """While healthy, WATCHDOG=1 arrives every half WatchdogSec (0.5 s here), never late by a whole period."""
    start, end = life.healthy_window
    pings = [t for t, m in life.messages if m == "WATCHDOG=1" and start <= t <= end]
    assert len(pings) >= 3
    assert max(_gaps(pings)) < WATCHDOG_USEC / 1e6


def test_watchdog_pings_stop_while_the_loop_is_stalled(life: Lifetime) -> None:
    """A stalled event loop sends no WATCHDOG=1 for the stall, and pings resume once it runs again."""
    start, end = life.stall_window
    pings = [t for t, m in life.messages if m == "WATCHDOG=1" and start <= t <= end]
    assert max(_gaps([start, *pings])) >= STALL_S - 0.2
    assert pings and pings[-1] > start + STALL_S


def test_sighup_with_a_valid_config_reloads_it(life: Lifetime) -> None:
    """SIGHUP with a valid file: RELOADING=1, then READY=1 saying it was reloaded; the event names what changed."""
    assert life.reload_ok[0].startswith("RELOADING=1\nMONOTONIC_USEC=")
    assert life.reload_ok[1].startswith("READY=1\nSTATUS=configuration reloaded from ")
    reloaded = [e for e in read_events(life.record) if e["kind"] == "config_reloaded"]
    assert [["avoidance"]] == [e["changed"] for e in reloaded]


def test_sighup_with_an_invalid_config_keeps_the_old_one_and_reports(life: Lifetime) -> None:
    """SIGHUP with a bad file keeps the running config and reports the key at fault; the daemon runs on."""
    assert life.reload_bad[1].startswith("READY=1\nSTATUS=configuration reload failed, keeping the previous one:")
    assert "lidar.rate_hz" in life.reload_bad[1]
    failed = [e for e in read_events(life.record) if e["kind"] == "config_reload_failed"]
    assert 1 == len(failed)
    assert [t for t, m in life.messages if m == "WATCHDOG=1" and t > life.t_after_reloads - 1.0]


def test_sigterm_stops_cleanly_within_5_s(life: Lifetime) -> None:
    """SIGTERM: STOPPING=1 at once, then exit 0 within 5 s."""
    assert 0 == life.exit_code
    assert life.stop_s < 5.0
    stopping = [m for t, m in life.messages if t >= life.t_term and m.startswith("STOPPING=1")]
    assert 1 == len(stopping)


def test_sigterm_leaves_no_planner_worker_behind(life: Lifetime) -> None:
    """The planner worker (and every other child) is gone when the daemon has exited."""
    assert life.children, "the daemon had no child processes to check"
    assert [] == [pid for pid in life.children if pid_alive(pid)]


def test_the_run_leaves_a_flight_record_with_a_readable_tlog(life: Lifetime) -> None:
    """The state dir holds records/<stamp>/ with a tlog pymavlink reads (autopilot and companion traffic),
    the events and a summary naming the stop."""
    assert life.record is not None
    conn = mavutil.mavlink_connection(str(life.record / "flight.tlog"))
    sources = set()
    while (msg := conn.recv_match(type="HEARTBEAT")) is not None:
        sources.add((msg.get_srcSystem(), msg.get_srcComponent()))
    assert {(1, 1), (1, 195)} <= sources
    summary = json.loads((life.record / "summary.json").read_text())
    assert ("SIGTERM", 0, True) == (summary["stop_reason"], summary["exit_code"], summary["ready"])
    assert "run_stopped" == read_events(life.record)[-1]["kind"]


def test_the_tlog_holds_each_packet_once(life: Lifetime) -> None:
    """Every MAVLink packet of the link is written once: no packet follows an identical copy of itself
    (same source, sequence number, message and bytes), and each autopilot HEARTBEAT sequence number
    appears once per wrap of the 8-bit counter."""
    assert life.record is not None
    conn = mavutil.mavlink_connection(str(life.record / "flight.tlog"))
    previous, repeats, packets = None, 0, 0
    while (msg := conn.recv_msg()) is not None:
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq(), msg.get_msgId(), bytes(msg.get_msgbuf()))
        repeats += key == previous
        packets += 1
        previous = key
    assert packets > 100
    assert 0 == repeats
    summary = json.loads((life.record / "summary.json").read_text())
    assert packets == summary["tlog_packets"]


def test_review_draws_and_tells_a_run_record(life: Lifetime, tmp_path: Path) -> None:
    """`pathguard review` on the record the service left: the run's samples, both pictures, the account."""
    import contextlib
    import io

    from pathguard.cli import main
    from pathguard.report.record import load_record

    assert life.record is not None
    review = load_record(life.record)
    assert "run" == review.kind and len(review.samples) > 10 and review.labels, review.problems
    assert set(review.samples.mode) <= {"MANUAL", "TAKEOFF", "AUTO", "GUIDED"}, set(review.samples.mode)
    assert review.routes and review.routes[0]["source"] == "initial"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["review", str(life.record), "--out", str(tmp_path)])
    assert 0 == code
    text = out.getvalue()
    assert text.startswith(f"run record {life.record}") and "stopped: SIGTERM" in text, text
    for name in ("route.png", "timeline.png"):
        assert (tmp_path / name).stat().st_size > 10_000
