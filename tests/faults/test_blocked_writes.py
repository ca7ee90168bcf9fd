"""A full card and a stalled journal: the event log and the log lines never end or hold the daemon."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import pytest

from pathguard.report.events import EventLog
from pathguard.testing import SimHarness
from pathguard.writer_thread import WriterThread

FULL = Path("/dev/full")
needs_dev_full = pytest.mark.skipif(not FULL.exists(), reason="/dev/full is not on this machine")
SCENARIO = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "left_turn.toml"


@needs_dev_full
def test_event_log_on_a_full_card_counts_the_failures_and_keeps_every_event() -> None:
    """Writing to /dev/full fails with ENOSPC: emit neither raises nor loses the event in memory,
    listeners still hear it, and the failures are counted."""
    heard = []
    log = EventLog(FULL)
    log.listeners.append(heard.append)
    for i in range(500):
        log.emit("tick", i=i, note="x" * 100)
    log.flush()
    assert log.write_errors > 0
    assert 500 == len(log.of_kind("tick")) == len(heard)
    log.close()


def test_a_sink_nobody_reads_never_blocks_the_writer(tmp_path: Path) -> None:
    """A FIFO whose reader never reads fills after 64 KiB; 2 MB of events still return at once
    (emitting runs in a thread here only so that a regression fails instead of hanging)."""
    fifo = tmp_path / "journal"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # opened, never read
    try:
        log = EventLog(fifo)
        done = threading.Event()

        def emit_many() -> None:
            for i in range(10_000):
                log.emit("tick", i=i, note="y" * 180)
            done.set()

        threading.Thread(target=emit_many, daemon=True).start()
        assert done.wait(20.0), "emit blocked on a stalled sink"
        assert 10_000 == log.counts["tick"]
        assert log._lines is not None and log._lines.flush(0.2) is False  # the stall is real: still pending
    finally:
        os.close(reader)  # the writer's blocked write now fails with EPIPE: counted, not raised
    log.close()


def test_the_writer_bounds_what_it_holds_for_a_stalled_sink() -> None:
    """A sink that blocks: at most max_pending lines are held, the oldest dropped and counted."""
    gate = threading.Event()

    class Stalled:
        def write(self, text: str) -> None:
            gate.wait(10.0)

        def flush(self) -> None:
            pass

    writer = WriterThread(Stalled(), max_pending=100)
    for i in range(1000):
        writer.write(f"{i}\n")
    assert writer.dropped >= 800
    gate.set()
    assert writer.flush(5.0)
    writer.close()


@needs_dev_full
async def test_a_flight_with_its_event_log_on_a_full_card_completes(tmp_path: Path, monkeypatch) -> None:
    """The flight's event log on a full card (/dev/full): the daemon flies left_turn to the end and
    avoids the tower; the write failures are counted."""
    from pathguard.service import sim_flight

    monkeypatch.setattr(sim_flight, "EventLog", lambda path, **kw: EventLog(FULL, **kw))
    async with SimHarness(SCENARIO, speedup=20.0, out_dir=tmp_path) as h:
        assert await h.finished(timeout=120)
        summary = h.write_report()
        errors = h.flight.events.write_errors
    assert summary["completed"] and 0 == summary["collisions"]
    assert summary["reroutes"] >= 1
    assert errors > 0
    assert json.loads((tmp_path / "summary.json").read_text())["completed"]
