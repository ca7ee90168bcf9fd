"""The flight record: one folder per run under the state directory, rotated by count and size.

``<state_dir>/records/<YYYYmmdd-HHMMSS>/`` holds ``flight.tlog`` (the MAVLink traffic in
pymavlink's telemetry-log format, opened by Mission Planner, MAVExplorer and UAV Log Viewer),
``events.jsonl`` (the event log), ``timeline.jsonl`` (the flight sampled for its review),
``summary.json``, and the review's ``route.png`` and ``timeline.png``. Only folders with that name pattern are
ever deleted, oldest (by name) first.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import struct
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO

from pathguard.logs import get_logger

log = get_logger("flight_record")

RECORDS = "records"
TLOG, EVENTS, SUMMARY, TIMELINE = "flight.tlog", "events.jsonl", "summary.json", "timeline.jsonl"
_NAME = re.compile(r"^\d{8}-\d{6}(-\d+)?$")
_MB = 1024 * 1024


def state_dir_from_env(default: str | Path) -> Path:
    """``$STATE_DIRECTORY`` (set by systemd's ``StateDirectory=``) if present, else ``default``."""
    env = os.environ.get("STATE_DIRECTORY", "")
    # systemd joins several directories with ':'; the unit declares one.
    return Path(env.split(":", 1)[0]) if env else Path(default)


def _tree_size(path: Path) -> int:
    total = 0
    for root, _dirs, files in os.walk(path):
        for name in files:
            with contextlib.suppress(OSError):  # removed while we looked
                total += os.lstat(os.path.join(root, name)).st_size
    return total


def record_folders(records_dir: Path) -> list[Path]:
    """The run folders under ``records_dir``, oldest first."""
    if not records_dir.is_dir():
        return []
    return sorted((p for p in records_dir.iterdir() if p.is_dir() and not p.is_symlink() and _NAME.match(p.name)),
                  key=lambda p: _sort_key(p.name))


def _sort_key(name: str) -> tuple[str, int]:
    stamp, _, n = name.partition("-")[2].partition("-")
    return (name[:8] + stamp, int(n) if n else 0)


def rotate(records_dir: Path, keep: int, max_total_bytes: int, protect: Path | None = None) -> list[Path]:
    """Delete the oldest run folders until at most ``keep`` remain and they total at most
    ``max_total_bytes``; ``protect`` (the current run) is never deleted. Returns what went."""
    folders = record_folders(records_dir)
    sizes = {p: _tree_size(p) for p in folders}
    total = sum(sizes.values())
    removed: list[Path] = []
    for folder in folders:
        if len(folders) - len(removed) <= keep and total <= max_total_bytes:
            break
        if protect is not None and folder.resolve() == protect.resolve():
            continue
        try:
            shutil.rmtree(folder)
        except OSError as exc:
            log.warning("flight_record_rotate_failed", folder=str(folder), error=str(exc))
            continue
        removed.append(folder)
        total -= sizes[folder]
    if removed:
        log.info("flight_records_rotated", removed=[p.name for p in removed], kept_bytes=total)
    return removed


@dataclass(frozen=True)
class FlightRecord:
    """One run's record folder and the rotation limits it was opened with."""

    folder: Path
    keep: int
    max_total_bytes: int

    @classmethod
    def open(cls, state_dir: str | Path, keep: int = 20, max_total_mb: float = 200.0,
             now: datetime | None = None) -> FlightRecord:
        """Create ``<state_dir>/records/<timestamp>/`` and rotate older records away."""
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        records = Path(state_dir) / RECORDS
        records.mkdir(parents=True, exist_ok=True)
        stamp = (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")
        folder = records / stamp
        n = 1
        while True:
            try:
                folder.mkdir()
                break
            except FileExistsError:  # two runs within one second
                n += 1
                folder = records / f"{stamp}-{n}"
        record = cls(folder=folder, keep=keep, max_total_bytes=int(max_total_mb * _MB))
        record.rotate()
        log.info("flight_record_opened", folder=str(folder))
        return record

    @property
    def tlog_path(self) -> Path:
        return self.folder / TLOG

    @property
    def events_path(self) -> Path:
        return self.folder / EVENTS

    @property
    def timeline_path(self) -> Path:
        return self.folder / TIMELINE

    @property
    def summary_path(self) -> Path:
        return self.folder / SUMMARY

    def rotate(self) -> list[Path]:
        """Apply the limits again (a long run grows); the current folder always stays."""
        return rotate(self.folder.parent, self.keep, self.max_total_bytes, protect=self.folder)

    def write_summary(self, summary: dict[str, Any]) -> Path:
        """Write ``summary.json`` atomically (a power cut leaves the old or the new one)."""
        tmp = self.summary_path.with_suffix(".json.tmp")
        with tmp.open("w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2, default=str)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.summary_path)
        return self.summary_path


class TlogWriter:
    """Appends MAVLink packets to a ``.tlog``: each one preceded by its receive time as an 8-byte
    big-endian count of microseconds since the epoch, the low two bits holding the link number
    (what pymavlink's ``mavutil`` writes and its ``mavlogfile`` reads).

    Thread-safe (MAVSDK callbacks arrive on their own threads). A write error (card full) is
    logged once and the record stops; it never reaches the caller.
    """

    def __init__(self, path: str | Path, *, flush_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        self._file: BinaryIO | None = self.path.open("ab")  # held open for the run
        self._lock = threading.Lock()
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self.packets = 0
        self.bytes = 0
        self.failed = False

    def write(self, packet: bytes, t: float | None = None, link: int = 0) -> None:
        """Record one MAVLink packet received (or sent) at Unix time ``t`` (default: now)."""
        usec = (int((time.time() if t is None else t) * 1e6) & ~3) | (link & 3)
        data = struct.pack(">Q", usec) + bytes(packet)
        with self._lock:
            if self._file is None:
                return
            try:
                self._file.write(data)
                now = time.monotonic()
                if now - self._last_flush >= self._flush_interval_s:
                    self._file.flush()
                    self._last_flush = now
            except OSError as exc:
                self._fail(exc)
                return
            self.packets += 1
            self.bytes += len(data)

    def flush(self) -> None:
        """Push buffered packets to the file (and the file to the card)."""
        with self._lock:
            if self._file is None:
                return
            try:
                self._file.flush()
                os.fsync(self._file.fileno())
            except OSError as exc:
                self._fail(exc)

    def close(self) -> None:
        self.flush()
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None

    def _fail(self, exc: OSError) -> None:
        log.error("tlog_write_failed", path=str(self.path), error=str(exc), packets=self.packets)
        self.failed = True
        with contextlib.suppress(OSError):
            self._file.close()  # type: ignore[union-attr]
        self._file = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TlogTap:
    """A link byte tap for a ``TlogWriter``: the link hands over one whole frame at a time, stamped on arrival;
    received frames are link 0, sent ones link 1."""

    def __init__(self, writer: TlogWriter) -> None:
        self.writer = writer

    def __call__(self, frame: bytes, incoming: bool) -> None:
        self.writer.write(frame, time.time(), link=0 if incoming else 1)
