"""Writes that never block the event loop and never raise into it.

A log line or an event is handed to a thread that owns the file (or stream) and writes it; the
caller only appends to a bounded queue. A full card (ENOSPC), a stream nobody reads, a closed
file: counted and remembered, never an exception on the loop, and the writes after it are tried
again (space may come back). When the queue is full the oldest pending lines are dropped and
counted, so memory stays bounded however long the sink stalls.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import threading
import weakref
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

MAX_PENDING = 50_000  # lines; at ~200 bytes each, ~10 MB at most while a sink stalls
_live: weakref.WeakSet[WriterThread] = weakref.WeakSet()


class WriterThread:
    """One sink (anything with ``write`` and ``flush``), written by its own daemon thread."""

    def __init__(self, sink: Any, *, name: str = "writer", max_pending: int = MAX_PENDING,
                 on_error: Callable[[BaseException], None] | None = None,
                 render: Callable[[Any], str] = str) -> None:
        self.sink = sink
        self._render = render  # runs in the writer thread: the caller queues the object as it is
        self.name = name
        self.errors = 0
        self.dropped = 0
        self.last_error: str | None = None
        self._on_error = on_error
        self._pending: deque[Any] = deque()
        self._max = max_pending
        self._cond = threading.Condition()
        self._closed = False
        self._thread: threading.Thread | None = None
        _live.add(self)

    def write(self, item: Any) -> None:
        """Queue ``item`` (text, or what ``render`` turns into text); returns at once."""
        with self._cond:
            if self._closed:
                return
            if len(self._pending) >= self._max:
                self._pending.popleft()
                self.dropped += 1
            self._pending.append(item)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=f"pathguard-{self.name}", daemon=True)
                self._thread.start()
            self._cond.notify()

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait (up to ``timeout_s``) until everything queued so far is written and flushed."""
        with self._cond:
            if self._thread is None or self._closed:
                return True
            done = threading.Event()
            self._pending.append(done)
            self._cond.notify()
        return done.wait(timeout_s)

    def close(self, timeout_s: float = 2.0) -> None:
        """Write what is queued, then stop the thread (the sink itself stays open: its owner closes it)."""
        self.flush(timeout_s)
        with self._cond:
            self._closed = True
            self._cond.notify()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._pending and not self._closed:
                    self._cond.wait()
                if not self._pending and self._closed:
                    return
                batch = list(self._pending)
                self._pending.clear()
            lines = [b for b in batch if not isinstance(b, threading.Event)]
            if lines:
                self._write(lines)
            for marker in batch:
                if isinstance(marker, threading.Event):
                    marker.set()

    def _write(self, items: list[Any]) -> None:
        try:
            self.sink.write("".join(map(self._render, items)))
            self.sink.flush()
        except (OSError, ValueError, TypeError) as exc:  # ENOSPC, EIO, a closed file, an unrenderable item
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            if self._on_error is not None:
                with contextlib.suppress(Exception):  # an error report must not end the writer
                    self._on_error(exc)


@atexit.register
def _drain_all() -> None:
    for writer in list(_live):
        writer.flush(1.0)


class JsonLinesFile:
    """A file of JSON lines appended by a ``WriterThread``: the object is serialised in the thread,
    and the first failed write is reported once through ``on_error`` (a full card fails them all)."""

    def __init__(self, path: str | Path, *, name: str, on_error: Callable[[BaseException], None],
                 default: Callable[[Any], Any] | None = None, compact: bool = False) -> None:
        self._file: TextIO | None = Path(path).open("a", encoding="utf-8")  # noqa: SIM115 (held open for the run)
        self._told = False
        self._report = on_error
        self._writer: WriterThread | None = WriterThread(
            self._file, name=name, on_error=self._failed,
            render=lambda row: json.dumps(row, separators=(",", ":") if compact else None, default=default) + "\n")

    @property
    def errors(self) -> int:
        return self._writer.errors if self._writer is not None else 0

    def _failed(self, exc: BaseException) -> None:
        if not self._told:
            self._told = True
            self._report(exc)

    def write(self, row: Any) -> None:
        if self._writer is not None:
            self._writer.write(row)

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Returns once every row so far is in the file (or counted as failed): True, or False when
        ``timeout_s`` passed first (a stalled sink)."""
        return self._writer.flush(timeout_s) if self._writer is not None else True

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._file is not None:
            with contextlib.suppress(OSError):  # the buffered tail of a full card
                self._file.close()
            self._file = None
