"""The one interface every LIDAR driver implements.

A driver yields ``Reading``s in the body frame (azimuth clockwise from the nose, elevation up)
and keeps a ``DriverStatus``. ``range_m`` is ``None`` when the sensor saw no return within its
range (the direction is clear); readings the sensor itself flags as invalid (saturation,
garbage) are not yielded but counted in ``status.errors`` by kind.
"""

from __future__ import annotations

import asyncio
import time
from collections import Counter, deque
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

# Error kinds that each stand for one frame the sensor sent but that gave no reading; the
# others (garbage_bytes, port_lost, config_*) are about the link, not about frames.
FRAME_ERROR_KINDS = frozenset({"bad_checksum", "bad_crc", "bad_length", "invalid_range", "invalid_angle",
                               "strength_saturation", "ambient_saturation", "busy_timeout"})


class Reading(NamedTuple):
    t_monotonic: float
    azimuth_deg: float
    elevation_deg: float
    range_m: float | None
    signal: float
    aim_deg: float = 0.0  # a pointer's turn of its pattern when taken (``PointingSchedule.aim``): azimuth less it bins


@dataclass
class DriverStatus:
    """Sensor-level health the daemon reads to decide a failsafe."""

    connected: bool = False
    readings: int = 0
    errors: Counter[str] = field(default_factory=Counter)
    readings_per_s: float = 0.0
    last_reading_t: float | None = None
    # Readings thrown away because the consumer fell behind (not sensor errors).
    dropped: int = 0
    # Times the device was (re)opened after being missing or lost.
    connects: int = 0
    _window_t: float = field(default_factory=time.monotonic, repr=False)
    _window_n: int = field(default=0, repr=False)

    def count_reading(self, t: float) -> None:
        self.readings += 1
        self._window_n += 1
        self.last_reading_t = t
        span = t - self._window_t
        if span >= 1.0:
            self.readings_per_s = self._window_n / span
            self._window_t, self._window_n = t, 0

    def count_error(self, kind: str, n: int = 1) -> None:
        self.errors[kind] += n

    def healthy(self, now: float, stale_s: float) -> bool:
        return (self.connected and self.last_reading_t is not None
                and now - self.last_reading_t <= stale_s)

    @property
    def error_ratio(self) -> float:
        bad = sum(self.errors.values())
        return bad / max(1, bad + self.readings)

    @property
    def valid_ratio(self) -> float:
        """Readings over readings plus frames that failed (bad checksum, invalid range, ...)."""
        bad = sum(n for kind, n in self.errors.items() if kind in FRAME_ERROR_KINDS)
        return self.readings / max(1, self.readings + bad)

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready copy for status reports."""
        return {"connected": self.connected, "readings": self.readings,
                "readings_per_s": round(self.readings_per_s, 1), "errors": dict(self.errors),
                "error_ratio": round(self.error_ratio, 4), "dropped": self.dropped,
                "connects": self.connects, "last_reading_t": self.last_reading_t}


@runtime_checkable
class LidarDriver(Protocol):
    """An async source of readings; ``readings()`` runs until cancelled and never raises on bad
    input (it counts it). ``close()`` releases the device."""

    status: DriverStatus

    def readings(self) -> AsyncIterator[Reading]: ...

    async def close(self) -> None: ...


class ReadingBuffer:
    """Bounded hand-off from a device callback to the one consumer of ``readings()``.

    Oldest readings go first when the consumer falls behind: the newest state matters, and
    memory stays bounded. Must be fed from the event loop's thread (a worker thread uses
    ``loop.call_soon_threadsafe(buffer.put, reading)``).
    """

    def __init__(self, status: DriverStatus, maxlen: int = 1024) -> None:
        self._items: deque[Reading] = deque()
        self._maxlen = maxlen
        self._status = status
        self._event = asyncio.Event()

    def __len__(self) -> int:
        return len(self._items)

    def put(self, reading: Reading) -> None:
        if len(self._items) >= self._maxlen:
            self._items.popleft()
            self._status.dropped += 1
        self._items.append(reading)
        self._status.count_reading(reading.t_monotonic)
        self._event.set()

    async def stream(self) -> AsyncIterator[Reading]:
        items, event = self._items, self._event
        while True:
            while items:
                yield items.popleft()
            event.clear()
            await event.wait()


class BufferedDriver:
    """A driver whose device feeds a ``ReadingBuffer`` from a task or thread: ``readings()`` starts
    the device, streams the buffer, and closes the device when its consumer stops. Subclasses set
    ``_buffer`` and define ``_start()`` (idempotent) and ``close()``."""

    _buffer: ReadingBuffer

    def _start(self) -> None:
        raise NotImplementedError

    async def close(self) -> None:
        raise NotImplementedError

    async def readings(self) -> AsyncIterator[Reading]:
        self._start()
        try:
            async for reading in self._buffer.stream():
                yield reading
        finally:
            await self.close()
