"""The flight state on disk: replaced whole, an unreadable file reported and treated as none, a
failed write survived, and a wake-up writes at once."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

from pathguard.service.flight_state import FlightStateStore


def test_save_replaces_the_file_whole_and_load_reads_it_back(tmp_path: Path) -> None:
    store = FlightStateStore(tmp_path / "flight_state.json")
    assert store.load() is None
    assert store.save({"epoch": 3, "visited": [0, 2]})
    assert store.save({"epoch": 4, "visited": [0, 2, 1]})
    assert {"epoch": 4, "visited": [0, 2, 1]} == FlightStateStore(store.path).load()
    assert [store.path] == list(tmp_path.iterdir())  # no temporary file left beside it
    assert 2 == store.writes
    assert store.save({"epoch": 4, "visited": [0, 2, 1]}) and 2 == store.writes  # unchanged: not written


def test_save_now_is_not_overwritten_by_an_older_snapshot_and_is_fsynced_after(tmp_path: Path) -> None:
    """The thread's snapshot made before a reflex's save_now lands after it: the newer one stays;
    the thread's next write of the same state is still made (fsynced), not skipped as unchanged."""
    store = FlightStateStore(tmp_path / "flight_state.json")
    older = store.take()  # the thread's snapshot, made before the obstacle
    assert store.save_now({"epoch": 5, "obstacles": [1]})
    assert store.save({"epoch": 4, "obstacles": []}, older)
    assert {"epoch": 5, "obstacles": [1]} == FlightStateStore(store.path).load()
    assert 1 == store.writes
    assert store.save({"epoch": 5, "obstacles": [1]}, store.take()) and 2 == store.writes
    assert [store.path] == list(tmp_path.iterdir())


def test_an_unreadable_state_is_reported_and_treated_as_none(tmp_path: Path) -> None:
    path = tmp_path / "flight_state.json"
    path.write_text('{"epoch": 3, "visited": [0,')
    assert FlightStateStore(path).load() is None
    path.write_text("[1, 2]")
    assert FlightStateStore(path).load() is None


def test_a_write_that_fails_is_counted_not_raised(tmp_path: Path) -> None:
    """The state directory is not a directory (a card gone wrong): save says False and counts it."""
    (tmp_path / "state").write_text("a file, not a folder")
    store = FlightStateStore(tmp_path / "state" / "flight_state.json")
    assert (False, 1, 0) == (store.save({"epoch": 1}), store.errors, store.writes)


async def test_keep_writes_at_once_when_woken(tmp_path: Path) -> None:
    """With a 10 s period, a wake-up still gets the new state on disk within a fraction of a second."""
    store = FlightStateStore(tmp_path / "flight_state.json")
    state = {"epoch": 0}
    wake = asyncio.Event()
    keeping = asyncio.create_task(store.keep(lambda: dict(state), period_s=10.0, wake=wake))
    await asyncio.sleep(0.05)
    state["epoch"] = 7
    wake.set()
    for _ in range(50):
        await asyncio.sleep(0.01)
        if store.path.exists() and json.loads(store.path.read_text())["epoch"] == 7:
            break
    assert 7 == json.loads(store.path.read_text())["epoch"]
    state["epoch"] = 8
    keeping.cancel()
    await asyncio.gather(keeping, return_exceptions=True)
    assert 8 == json.loads(store.path.read_text())["epoch"]  # the last state, written on the way out
