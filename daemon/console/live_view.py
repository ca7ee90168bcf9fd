"""The live view on a terminal: one status line redrawn in place at the bottom, log lines above it.

Log lines and redraws come from different threads (structlog's writer thread, the event loop), so
both go through one lock and each write first clears the status row: a log line never shares a row
with the status line. The status line is cut to the terminal's width, since a wrapped line could not
be redrawn in place.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import shutil
import threading
from collections.abc import AsyncIterator, Callable
from typing import Any, TextIO

from pathguard.console.pilot_lines import pilot_line
from pathguard.sensing.sweep import TABLE_ORDER

CLEAR_ROW = "\r\x1b[2K"
REDRAW_S = 0.25  # wall seconds between redraws
REDRAW_ON = frozenset({"mode", "obstacle", "decision", "reroute", "climb", "tp_reached", "sga_active", "failsafe",
                       "failsafe_cleared", "link_lost", "link_restored", "home_reached"})
SECTOR_ORDER = ("head", *[s for s in TABLE_ORDER if s != "head"])


class LogSink:
    """What structlog writes to under a live view: whole lines go above the status line."""

    pilot_line = staticmethod(pilot_line)  # logs.configure_logging: a pilot's lines at the default level

    def __init__(self, view: LiveView) -> None:
        self._view = view
        self._partial = ""

    def write(self, text: str) -> int:
        text = self._partial + text
        *lines, self._partial = text.split("\n")
        if lines:
            self._view.write_lines(lines)
        return len(text)

    def flush(self) -> None:
        self._view.flush()

    def isatty(self) -> bool:
        return True


class LiveView:
    """``view = LiveView(sys.stderr, status)``; ``view.log_sink`` for structlog; ``await view.run()``."""

    def __init__(self, stream: TextIO, status: Callable[[], str]) -> None:
        self.stream = stream
        self.status = status
        self.log_sink = LogSink(self)
        self._lock = threading.Lock()
        self._line = ""
        self._wake: asyncio.Future | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def poke(self, event: dict[str, Any] | None = None) -> None:
        """Redraw now (an event listener: a 0.4 s GUIDED turn at speedup 25 falls between two redraws)."""
        if event is not None and event.get("kind") not in REDRAW_ON:
            return
        if self._loop is not None and self._wake is not None:
            with contextlib.suppress(RuntimeError):  # the loop has closed
                self._loop.call_soon_threadsafe(_settle, self._wake)

    @staticmethod
    def wanted(stream: Any) -> bool:
        """A live view only on a terminal (off one: JSON lines, no progress line)."""
        return bool(getattr(stream, "isatty", lambda: False)())

    def _width(self) -> int:
        return max(20, shutil.get_terminal_size((100, 24)).columns - 1)

    def write_lines(self, lines: list[str]) -> None:
        with self._lock:
            self.stream.write(CLEAR_ROW + "".join(line + "\n" for line in lines) + self._line)
            self.stream.flush()

    def flush(self) -> None:
        with self._lock, contextlib.suppress(Exception):
            self.stream.flush()

    def redraw(self) -> None:
        try:
            line = self.status()
        except Exception as exc:  # a status that cannot be read is shown, not raised into the flight
            line = f"status unavailable: {type(exc).__name__}"
        with self._lock:
            self._line = line[: self._width()]
            self.stream.write(CLEAR_ROW + self._line)
            self.stream.flush()

    @contextlib.asynccontextmanager
    async def shown(self, status: Callable[[], str]) -> AsyncIterator[LiveView]:
        """The view drawn (``status`` gives its line) while the block runs; its last line stays after."""
        self.status = status
        task = asyncio.create_task(self.run(), name="live-view")
        try:
            yield self
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def run(self) -> None:
        # A future per wait, settled by the timer or a poke: a plain await that a cancel always ends
        # (asyncio.wait_for in 3.11 can lose a cancel that races the event it waits for).
        self._loop = loop = asyncio.get_running_loop()
        try:
            while True:
                self.redraw()
                self._wake = wake = loop.create_future()
                timer = loop.call_later(REDRAW_S, _settle, wake)
                try:
                    await wake
                finally:
                    timer.cancel()
        finally:
            with self._lock:
                self.stream.write(CLEAR_ROW + self._line + "\n")  # the last status stays, on its own row
                self._line = ""
                self.stream.flush()


def _settle(future: asyncio.Future) -> None:
    if not future.done():
        future.set_result(None)


def _num(value: float | None, fmt: str) -> str:
    return format(value, fmt) if value is not None and math.isfinite(value) else "-"


def status_line(daemon: Any, now_s: float | None, waiting: str = "") -> str:
    """Time, mode by name, TPs, altitude, airspeed, the five sector ranges (blocked ones, now or since
    the last line, in capitals and brackets), LIDAR rate and link state; before the flight, what the
    daemon waits for."""
    head = f"t {_num(now_s, '7.1f')} s"
    d = daemon.decision if daemon is not None else None
    vehicle = daemon.vehicle if daemon is not None else None
    if d is None or vehicle is None or daemon.reader is None:
        return f"{head} | {waiting or 'starting'}..."
    s = vehicle.state
    sweep = daemon.reader.sweep
    blocked = daemon.reader.blocked_recently()
    sectors = []
    for name in SECTOR_ORDER:
        if name not in sweep.sectors:
            continue
        if name in blocked:
            sectors.append(f"{name.upper()}[{_num(blocked[name], '.1f')}]")
        else:
            sectors.append(f"{name} {_num(sweep[name].range_m, '.1f')}")
    lidar = f"{sweep.health.readings_per_s:.0f} Hz" if sweep.healthy else "UNHEALTHY"
    return (f"{head} | {s.mode} | TPs {len(d.visited)}/{len(d.tps_xy)} | alt {_num(s.alt_rel_m, '5.1f')} m | "
            f"as {_num(s.airspeed_m_s, '4.1f')} m/s | {' '.join(sectors)} | lidar {lidar} | "
            f"link {'up' if s.link_ok else 'LOST'}")
