"""Sensor emulators that speak the vendors' byte formats on the master side of a pseudo-terminal.

They stand in for the hardware in tests, the benchmark and ``pathguard lidar`` dry runs: the
driver under test opens the pty's slave path with pyserial exactly as it would a USB adapter.
Frames are written on a fixed schedule (``rate_hz`` from ``start``) in one ``os.write`` per
wake-up; ``write_times[k]`` records when frame k left (for latency measurements).
"""

from __future__ import annotations

import contextlib
import os
import select
import struct
import threading
import time
import tty
from collections.abc import Callable, MutableSequence
from dataclasses import dataclass, field

from pathguard.drivers import benewake, lightware


@dataclass
class Pty:
    """A pseudo-terminal pair in raw mode; ``path`` is what a driver opens."""

    master: int
    slave: int
    path: str

    @classmethod
    def open(cls) -> Pty:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no CR/LF translation: binary frames pass untouched
        os.set_blocking(master, False)
        return cls(master, slave, os.ttyname(slave))

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


def _write_all(fd: int, data: bytes, deadline_s: float = 0.05) -> int:
    """Write as much as the pty takes before ``deadline_s``; returns bytes written."""
    sent, end = 0, time.monotonic() + deadline_s
    view = memoryview(data)
    while sent < len(data):
        try:
            sent += os.write(fd, view[sent:])
        except BlockingIOError:
            if time.monotonic() > end:
                break
            select.select([], [fd], [], 0.002)
        except OSError:
            break
    return sent


@dataclass
class Emulator:
    """Base: a thread (``start``/``stop``) or a plain loop (``run``) feeding ``fd``."""

    fd: int
    rate_hz: float = 500.0
    max_frames: int | None = None
    write_times: MutableSequence[float] | None = None
    period_s: float = 0.0005
    sent: int = 0
    bytes_dropped: int = 0
    _stop: threading.Event = field(default_factory=threading.Event, repr=False)
    _thread: threading.Thread | None = field(default=None, repr=False)

    def frame(self, k: int) -> bytes:
        raise NotImplementedError

    def streaming(self) -> bool:
        return True

    def on_bytes(self, data: bytes) -> None:
        """Bytes the driver sent to the device."""

    def run(self, stop: Callable[[], bool] | None = None) -> None:
        stop = stop or self._stop.is_set
        t0 = time.monotonic()
        while not stop():
            with contextlib.suppress(BlockingIOError):
                try:
                    data = os.read(self.fd, 4096)
                except OSError:
                    data = b""
                if data:
                    self.on_bytes(data)
            now = time.monotonic()
            if self.streaming():
                due = int((now - t0) * self.rate_hz)
                if self.max_frames is not None:
                    due = min(due, self.max_frames)
                if due > self.sent:
                    chunk = b"".join(self.frame(k) for k in range(self.sent, due))
                    written = _write_all(self.fd, chunk)
                    self.bytes_dropped += len(chunk) - written
                    t_write = time.monotonic()
                    if self.write_times is not None:
                        for k in range(self.sent, min(due, len(self.write_times))):
                            self.write_times[k] = t_write
                    self.sent = due
            else:
                t0 = now - self.sent / self.rate_hz  # the schedule starts when streaming does
            time.sleep(self.period_s)

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, name=type(self).__name__, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None


@dataclass
class TFminiEmulator(Emulator):
    """Streams 9-byte frames; ``distance_cm(k)`` gives frame k's distance field (raw 16 bits,
    so special codes can be sent). Answers 0x5A commands by echoing them, as the TFmini-S does,
    unless ``answers_commands`` is False (the original TFmini)."""

    distance_cm: Callable[[int], int] = lambda k: 1000
    strength: int = 2000
    answers_commands: bool = True
    commands: list[bytes] = field(default_factory=list)
    _rx: bytearray = field(default_factory=bytearray, repr=False)

    def frame(self, k: int) -> bytes:
        return benewake.encode_frame(self.distance_cm(k), self.strength, 0x0960)

    def on_bytes(self, data: bytes) -> None:
        self._rx += data
        while True:
            start = self._rx.find(benewake.CMD_HEADER)
            if start < 0 or len(self._rx) < start + 2:
                break
            length = self._rx[start + 1]
            if length < 4 or len(self._rx) < start + length:
                if length < 4:
                    del self._rx[:start + 1]
                    continue
                break
            cmd = bytes(self._rx[start:start + length])
            del self._rx[:start + length]
            if benewake.checksum(cmd[:-1]) != cmd[-1]:
                continue
            self.commands.append(cmd)
            if cmd[2] == benewake.CMD_FRAME_RATE and len(cmd) == 6:
                self.rate_hz = float(int.from_bytes(cmd[3:5], "little")) or self.rate_hz
            if self.answers_commands:
                _write_all(self.fd, cmd)


@dataclass
class SF45BEmulator(Emulator):
    """Answers reads and writes of UPDATE_RATE, DISTANCE_OUTPUT and STREAM; streams
    DISTANCE_DATA_CM (distance, yaw angle) once STREAM = 5, sweeping ``sweep_deg`` back and forth.
    ``ignore_writes`` makes it drop the first N write requests (a sensor still booting)."""

    distance_cm: Callable[[int], int] = lambda k: 1500
    sweep_deg: float = 45.0
    ignore_writes: int = 0
    state: dict[int, int] = field(default_factory=lambda: {lightware.MSG_UPDATE_RATE: 1,
                                                           lightware.MSG_DISTANCE_OUTPUT: 0,
                                                           lightware.MSG_STREAM: 0})
    requests: list[lightware.Packet] = field(default_factory=list)
    parser: lightware.LightWareParser = field(default_factory=lightware.LightWareParser)

    def streaming(self) -> bool:
        return self.state[lightware.MSG_STREAM] == lightware.STREAM_DISTANCE_DATA_CM

    def frame(self, k: int) -> bytes:
        # A triangle sweep -sweep..+sweep, one step per reading.
        steps = 100
        phase = k % (2 * steps)
        frac = phase / steps if phase < steps else 2 - phase / steps
        angle_cdeg = round((-self.sweep_deg + 2 * self.sweep_deg * frac) * 100)
        return lightware.encode_packet(lightware.MSG_DISTANCE_DATA_CM,
                                       struct.pack("<hh", self.distance_cm(k), angle_cdeg))

    def on_bytes(self, data: bytes) -> None:
        for p in self.parser.feed(data):
            self.requests.append(p)
            if p.write and self.ignore_writes > 0:
                self.ignore_writes -= 1
                continue
            if p.msg_id not in self.state:
                continue
            if p.write:
                size = 1 if p.msg_id == lightware.MSG_UPDATE_RATE else 4
                if len(p.payload) == size:
                    self.state[p.msg_id] = int.from_bytes(p.payload, "little")
                    if p.msg_id == lightware.MSG_UPDATE_RATE:
                        self.rate_hz = float(lightware.UPDATE_RATES_HZ.get(self.state[p.msg_id], 50))
            value = self.state[p.msg_id]
            payload = bytes((value,)) if p.msg_id == lightware.MSG_UPDATE_RATE else struct.pack("<I", value)
            _write_all(self.fd, lightware.encode_packet(p.msg_id, payload))
