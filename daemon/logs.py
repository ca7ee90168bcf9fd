"""structlog set up once: JSON lines when not on a TTY (journald), console lines on a TTY.

A daemon logs through a writer thread (``queued=True``): a journal or terminal that reads slowly
never holds the event loop, and a line that cannot be written is counted, not raised."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from typing import Any, Literal

import structlog

from pathguard.writer_thread import WriterThread

LEVELS = ("debug", "info", "warning", "error", "critical")
LogFormat = Literal["auto", "json", "console"]


class CurrentStream:
    """``sys.stdout`` or ``sys.stderr`` as they are at each write, not as they were at set-up
    (a redirected or replaced stream, as under a test runner, never leaves a dead handle)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def write(self, text: str) -> int:
        return getattr(sys, self.name).write(text)

    def flush(self) -> None:
        getattr(sys, self.name).flush()

    def isatty(self) -> bool:
        return getattr(getattr(sys, self.name), "isatty", lambda: False)()


STDOUT, STDERR = CurrentStream("stdout"), CurrentStream("stderr")
_writers: dict[int, WriterThread] = {}  # per stream, for queued logging


class QueuedLogger:
    """structlog's logger end for ``queued`` logging: each rendered line goes to the stream's writer thread."""

    def __init__(self, writer: WriterThread) -> None:
        self._writer = writer

    def msg(self, message: str) -> None:
        self._writer.write(message + "\n")

    log = debug = info = warn = warning = error = critical = exception = fatal = failure = msg


def _queued_factory(stream) -> structlog.typing.WrappedLogger:
    writer = _writers.get(id(stream))
    if writer is None:
        writer = _writers[id(stream)] = WriterThread(stream, name="log")
    logger = QueuedLogger(writer)
    return lambda *args: logger


def flush_logs(timeout_s: float = 2.0) -> None:
    """Wait until every queued log line is written (before exit, or before reading a stream)."""
    for writer in list(_writers.values()):
        writer.flush(timeout_s)


_queued = False


class PilotRenderer:
    """Info events as the pilot's short line (``pilot(event)``; None drops the event), warnings and
    errors in full."""

    def __init__(self, pilot: Callable[[dict[str, Any]], str | None], full: structlog.typing.Processor) -> None:
        self.pilot = pilot
        self.full = full

    def __call__(self, logger: Any, name: str, event: dict[str, Any]) -> str:
        if event.get("level") in ("debug", "info"):
            line = self.pilot(event)
            if line is None:
                raise structlog.DropEvent
            return f"{str(event.get('timestamp', ''))[11:19]}  {line}"
        return self.full(logger, name, event)


def configure_logging(level: str = "info", fmt: LogFormat = "auto", stream=None, *, queued: bool | None = None) -> None:
    """Configure structlog for the process; safe to call again (the last call wins; ``queued``
    None keeps what the last call chose)."""
    global _queued
    if queued is not None:
        _queued = queued
    queued = _queued
    stream = stream if stream is not None else STDERR
    use_console = fmt == "console" or (fmt == "auto" and getattr(stream, "isatty", lambda: False)())
    renderer: structlog.typing.Processor = (
        structlog.dev.ConsoleRenderer(colors=False) if use_console else structlog.processors.JSONRenderer()
    )
    pilot = getattr(stream, "pilot_line", None)  # a live view's sink: at info, only what a pilot reads
    if use_console and pilot is not None and level != "debug":
        renderer = PilotRenderer(pilot, renderer)
    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.format_exc_info,
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(logging.getLevelNamesMapping()[level.upper()]),
        logger_factory=_queued_factory(stream) if queued else structlog.PrintLoggerFactory(file=stream),
        cache_logger_on_first_use=False,
    )


def get_logger(name: str) -> structlog.typing.FilteringBoundLogger:
    """A logger whose events carry ``component=name``; lazy, so a module-level logger follows
    whatever ``configure_logging`` set last."""
    return structlog.get_logger(component=name)
