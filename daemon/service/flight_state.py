"""The flight's state on disk, so a restart in flight carries on instead of starting over.

One JSON file in the state directory, replaced whole and atomically (written beside it, fsynced,
renamed over it, the directory fsynced): a kill at any instant leaves the old state or the new one,
never half of one. Writes run in a thread and only when the state changed; a write that fails
(card full) is logged and retried at the next change, never raised into the daemon. An unreadable
file is reported with its path and what was wrong, and treated as no state.

``save_now`` is the write that comes before an action a restart must know about (an obstacle the
reflex steers round): on the event loop, not fsynced (the kernel keeps it through the process's
death; the thread's fsynced write follows for power loss), and never overwritten by an older
snapshot the thread was still writing.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pathguard.logs import get_logger

log = get_logger("flight_state")

FILE_NAME = "flight_state.json"
PERSIST_PERIOD_S = 0.2
# Events after which the state is written at once, not at the next period.
WAKE_ON = frozenset({"obstacle", "obstacle_mapped", "decision", "upload", "plan_active", "nn_active", "sga_active",
                     "tp_reached", "failsafe", "failsafe_cleared", "adopted", "home_reached"})


class FlightStateStore:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.writes = 0
        self.errors = 0
        self._written: str | None = None  # the text in place
        self._durable: str | None = None  # ... and the last one fsynced
        self._lock = threading.Lock()  # orders the thread's rename and the loop's
        self._generation = 0  # of the snapshot last renamed into place
        self._taken = 0  # snapshots handed to a write so far

    def load(self) -> dict[str, Any] | None:
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except OSError as exc:
            log.error("flight_state_unreadable", path=str(self.path), error=str(exc))
            return None
        try:
            state = json.loads(text)
        except json.JSONDecodeError as exc:
            log.error("flight_state_unreadable", path=str(self.path),
                      error=f"line {exc.lineno} column {exc.colno}: {exc.msg}")
            return None
        if not isinstance(state, dict):
            log.error("flight_state_unreadable", path=str(self.path), error="expected a JSON object")
            return None
        self._written = self._durable = text
        return state

    def save(self, state: dict[str, Any], generation: int | None = None) -> bool:
        """Replace the file with ``state``, fsynced (blocking: call it from a thread); False if it
        failed. ``generation`` (from ``take()`` when the snapshot was made) keeps a newer one in place."""
        return self._write(state, self.take() if generation is None else generation, durable=True)

    def save_now(self, state: dict[str, Any]) -> bool:
        """Replace the file with ``state`` at once, not fsynced (a fraction of a millisecond: call it
        on the loop, before the action it records); False if it failed."""
        return self._write(state, self.take(), durable=False)

    def take(self) -> int:
        """A generation for a snapshot made now."""
        with self._lock:
            self._taken += 1
            return self._taken

    def _write(self, state: dict[str, Any], generation: int, *, durable: bool) -> bool:
        text = json.dumps(state, separators=(",", ":"), sort_keys=True)
        if text == (self._durable if durable else self._written):
            return True
        tmp = self.path.with_name(f".{self.path.name}.{'tmp' if durable else 'now.tmp'}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with tmp.open("w", encoding="utf-8") as f:
                f.write(text)
                if durable:
                    f.flush()
                    os.fsync(f.fileno())
            with self._lock:
                if generation < self._generation:  # a newer snapshot is in place already
                    tmp.unlink()
                    return True
                os.replace(tmp, self.path)
                self._generation = generation
                self._written = text
            if durable:
                fd = os.open(self.path.parent, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
                self._durable = text
        except OSError as exc:
            self.errors += 1
            log.error("flight_state_write_failed", path=str(self.path), error=str(exc))
            with contextlib.suppress(OSError):
                tmp.unlink()
            return False
        self.writes += 1
        return True

    def clear(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        self._written = self._durable = None

    async def keep(self, snapshot: Callable[[], dict[str, Any] | None], period_s: float = PERSIST_PERIOD_S,
                   wake: asyncio.Event | None = None) -> None:
        """Persist ``snapshot()`` whenever it changes, at least every ``period_s`` and at once when
        ``wake`` is set (an obstacle, a plan made active, a failsafe), until cancelled (then once more)."""
        try:
            while True:
                if wake is None:
                    await asyncio.sleep(period_s)
                else:
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(wake.wait(), period_s)
                    wake.clear()
                state = snapshot()
                if state is not None:
                    await asyncio.to_thread(self.save, state, self.take())
        finally:
            state = snapshot()
            if state is not None:
                with contextlib.suppress(Exception):
                    self.save(state)
