"""The event log: every decision, reroute, replan, upload and fault, as JSON lines.

One writer for the daemon; tests (and the harness) await events by kind. The file is written by
a thread (``WriterThread``): a slow or full card never holds the event loop, and a failed write
is counted (``write_errors``) and logged once, never raised into the decision path. Events carry the
monotonic time since the log opened (``t_s``) and, when a clock is given (the simulator's),
that clock too (``sim_t_s``).
"""

from __future__ import annotations

import asyncio
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pathguard.logs import get_logger
from pathguard.writer_thread import JsonLinesFile

log = get_logger("events")


class EventLog:
    def __init__(self, path: str | Path | None = None, *, clock: Callable[[], float] | None = None,
                 keep: int = 100_000) -> None:
        # Held open for the daemon's lifetime; close() releases it. Serialised in the writer thread too.
        self._lines = JsonLinesFile(path, name="events", on_error=self._write_failed,
                                    default=_jsonable) if path else None
        self._t0 = time.monotonic()
        self._clock = clock
        self._keep = keep
        self.events: list[dict[str, Any]] = []
        self.counts: Counter[str] = Counter()
        self._waiters: list[tuple[str, Callable[[dict], bool] | None, asyncio.Future]] = []
        self.listeners: list[Callable[[dict[str, Any]], None]] = []  # called with every event; keep them cheap

    def emit(self, kind: str, /, **fields: Any) -> dict[str, Any]:
        if "kind" in fields:
            raise ValueError("an event's fields cannot use the key 'kind'")
        event = {"t_s": round(time.monotonic() - self._t0, 4), "kind": kind}
        if self._clock is not None:
            event["sim_t_s"] = round(self._clock(), 3)
        event.update(fields)
        self.counts[kind] += 1
        if len(self.events) < self._keep:
            self.events.append(event)
        if self._lines is not None:
            self._lines.write(event)
        log.info(kind, **{k: v for k, v in fields.items() if not isinstance(v, list | dict)})
        for listener in list(self.listeners):
            try:
                listener(event)
            except Exception as exc:  # a broken listener must not break the emitter
                log.error("event_listener_failed", listener=repr(listener), error=repr(exc))
        for waiter in list(self._waiters):
            want, predicate, future = waiter
            if want == kind and not future.done() and (predicate is None or predicate(event)):
                future.set_result(event)
                self._waiters.remove(waiter)
        return event

    def now(self) -> float:
        """The time events are read by: the clock given (``sim_t_s``), else ``t_s``."""
        return self._clock() if self._clock is not None else time.monotonic() - self._t0

    def of_kind(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e["kind"] == kind]

    async def wait_for(self, kind: str, timeout: float, predicate: Callable[[dict], bool] | None = None,
                       *, seen: bool = True) -> dict[str, Any]:
        """The first event of ``kind`` (already logged when ``seen``, else the next one)."""
        if seen:
            for event in self.events:
                if event["kind"] == kind and (predicate is None or predicate(event)):
                    return event
        future: asyncio.Future = asyncio.get_running_loop().create_future()
        entry = (kind, predicate, future)
        self._waiters.append(entry)
        try:
            return await asyncio.wait_for(future, timeout)
        finally:
            if entry in self._waiters:
                self._waiters.remove(entry)

    @property
    def write_errors(self) -> int:
        return self._lines.errors if self._lines is not None else 0

    def _write_failed(self, exc: BaseException) -> None:
        log.error("event_log_write_failed", error=f"{type(exc).__name__}: {exc}")

    def flush(self) -> None:
        """Returns once every event so far is in the file (or counted as failed)."""
        if self._lines is not None:
            self._lines.flush()

    def close(self) -> None:
        if self._lines is not None:
            self._lines.close()


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "__dict__"):
        return vars(value)
    return str(value)
