"""A serial port read by the event loop itself: the port's file descriptor is registered with
``loop.add_reader``, so bytes are handled as soon as they arrive, with no thread and no polling.

Each wake-up reads everything the kernel holds (one ``os.read`` of up to 64 KiB) and hands it to
the protocol's ``on_data(data, t)`` with the arrival time. A port that is missing at start or
disappears (USB unplug: EIO/EOF on read, or the device node vanishing) is closed and reopened
with exponential backoff until it comes back; ``status.connected`` says which state we are in.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
from collections.abc import Awaitable, Callable

import serial

from pathguard.drivers.base import BufferedDriver, DriverStatus
from pathguard.drivers.error_log import ErrorLog
from pathguard.logs import get_logger

READ_CHUNK = 65536


class SerialLink:
    """Owns one serial port; ``run()`` keeps it open until cancelled."""

    def __init__(self, port: str, baud: int, on_data: Callable[[bytes, float], None],
                 status: DriverStatus, errors: ErrorLog,
                 on_connect: Callable[[], Awaitable[None]] | None = None,
                 backoff_s: tuple[float, float] = (0.05, 2.0)) -> None:
        self.port = port
        self.baud = baud
        self.on_data = on_data
        self.on_connect = on_connect
        self.status = status
        self.errors = errors
        self.backoff_min_s, self.backoff_max_s = backoff_s
        self.log = get_logger("lidar.serial")
        self._serial: serial.Serial | None = None
        self._lost: asyncio.Future[str] | None = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def write(self, data: bytes) -> bool:
        """Send bytes without blocking the loop; False if the port is closed or the write failed."""
        ser = self._serial
        if ser is None:
            return False
        try:
            written = os.write(ser.fileno(), data)
        except (BlockingIOError, InterruptedError):
            self.errors.error("write_would_block")
            return False
        except OSError as exc:
            self._mark_lost(f"write: {exc}")
            return False
        if written != len(data):
            self.errors.error("write_short")
            return False
        return True

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        backoff = self.backoff_min_s
        while True:
            try:
                self._open()
            except (OSError, serial.SerialException, ValueError) as exc:
                self.errors.error("port_missing", port=self.port, problem=str(exc))
                await asyncio.sleep(backoff)
                backoff = min(self.backoff_max_s, backoff * 2)
                continue
            backoff = self.backoff_min_s
            self._lost = loop.create_future()
            assert self._serial is not None
            fd = self._serial.fileno()
            loop.add_reader(fd, self._readable, fd)
            self.status.connected = True
            self.status.connects += 1
            self.log.info("lidar_port_open", port=self.port, baud=self.baud)
            try:
                if self.on_connect is not None:
                    connect = asyncio.ensure_future(self.on_connect())
                    # The device may vanish while it is being configured.
                    await asyncio.wait({connect, self._lost}, return_when=asyncio.FIRST_COMPLETED)
                    if not connect.done():
                        connect.cancel()
                        with contextlib.suppress(asyncio.CancelledError):
                            await connect
                    elif connect.exception() is not None:
                        self.errors.error("configure_failed", problem=repr(connect.exception()))
                why = await self._lost
                self.errors.error("port_lost", port=self.port, problem=why)
            finally:
                self._close(loop)
            await asyncio.sleep(backoff)

    def _open(self) -> None:
        # timeout=0: reads never block; exclusive so two pathguards do not share one sensor.
        ser = serial.Serial(self.port, self.baud, timeout=0, write_timeout=0, exclusive=True)
        self._serial = ser
        with contextlib.suppress(OSError, serial.SerialException):
            ser.reset_input_buffer()  # stale bytes from before we opened belong to nobody

    def _close(self, loop: asyncio.AbstractEventLoop) -> None:
        self.status.connected = False
        ser, self._serial = self._serial, None
        if ser is None:
            return
        with contextlib.suppress(Exception):
            loop.remove_reader(ser.fileno())
        with contextlib.suppress(Exception):
            ser.close()

    def _mark_lost(self, why: str) -> None:
        if self._lost is not None and not self._lost.done():
            self._lost.set_result(why)
        ser = self._serial
        if ser is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(ser.fileno())

    def _readable(self, fd: int) -> None:
        try:
            data = os.read(fd, READ_CHUNK)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:  # EIO: the far end (USB adapter, pty master) is gone
            self._mark_lost(str(exc))
            return
        if not data:
            self._mark_lost("end of file")
            return
        t = time.monotonic()
        try:
            self.on_data(data, t)
        except Exception as exc:  # a parser bug must not take the port down with it
            self.errors.error("parser_exception", problem=repr(exc))

    async def close(self) -> None:
        with contextlib.suppress(RuntimeError):
            self._close(asyncio.get_running_loop())


class SerialDriver(BufferedDriver):
    """What every UART driver shares: its ``SerialLink`` runs while ``readings()`` is iterated,
    and ``close()`` stops it. Subclasses set ``link``, ``parser``, ``_errors``, ``_buffer`` and
    ``TASK_NAME``."""

    TASK_NAME = "serial"
    link: SerialLink
    _task: asyncio.Task[None] | None = None

    def _feed(self, data: bytes) -> list:
        """What ``self.parser`` makes of ``data``; its errors go to the rate-limited error log."""
        parser = self.parser
        out = parser.feed(data)
        if parser.errors:
            for kind, count in parser.errors.items():
                self._errors.error(kind, count, offset=parser.offset)
            parser.errors.clear()
        return out

    def _start(self) -> None:
        if self._task is None or self._task.done():
            self._task = asyncio.create_task(self.link.run(), name=self.TASK_NAME)

    async def close(self) -> None:
        task, self._task = self._task, None
        if task is not None and not task.done():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        await self.link.close()
