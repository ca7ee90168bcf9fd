"""Garmin LIDAR-Lite v3 / v3HP over I2C (smbus2), the paper's own rangefinder.

Register use (Garmin LIDAR-Lite v3 Operation Manual, "Basic I2C Communication"/register map;
ArduPilot AP_RangeFinder_PulsedLightLRF.cpp; PX4 ll40ls):
- 0x00 ACQ_COMMAND: write 0x04 to measure with receiver bias correction, 0x03 without; Garmin
  recommends a bias-corrected acquisition every 100 readings. 0x00 resets to power-on defaults.
- 0x01 STATUS: bit 0 is the busy flag; poll until it clears before reading.
- 0x0f/0x10 FULL_DELAY high/low: the distance in cm, big-endian. The v3 reads both at once from
  0x8f (auto-increment bit 0x80); we default to two single-byte reads, which both the v3 and
  v3HP answer.
- Split transfers: the register address is a write of its own, then a separate read (the
  device does not answer repeated-start combined transfers reliably; ArduPilot sets
  ``set_split_transfers(true)``).
- 0x02 SIG_COUNT_VAL: maximum acquisition count (ArduPilot writes 0x80 for v3HP). A power
  cycle resets registers to their defaults, so like ArduPilot's checked registers we read
  0x02 back every ``check_every`` readings and, on a mismatch or repeated bus errors,
  reconfigure (and re-open the bus).

Distances: 0 or 1 cm is the no-signal answer -> ``range_m=None``; more than twice the rated
40 m is impossible (``invalid_range``); between 40 m and that, "no return within range".

I2C calls block, so the whole acquisition loop runs in ONE dedicated thread that hands each
reading to the event loop with ``loop.call_soon_threadsafe`` into a bounded buffer.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import Callable
from typing import Literal, Protocol

from pathguard.drivers.base import BufferedDriver, DriverStatus, Reading, ReadingBuffer
from pathguard.drivers.error_log import ErrorLog
from pathguard.drivers.pointing import PointingSchedule
from pathguard.logs import get_logger

ADDRESS = 0x62
REG_ACQ_COMMAND = 0x00
REG_STATUS = 0x01
REG_SIG_COUNT_VAL = 0x02
REG_ACQ_CONFIG = 0x04
REG_DIST_HIGH = 0x0F
REG_DIST_LOW = 0x10
REG_DIST_AUTO_INC = 0x8F
CMD_RESET = 0x00
CMD_MEASURE_NO_BIAS = 0x03
CMD_MEASURE_BIAS = 0x04
STATUS_BUSY = 0x01
RATED_MAX_CM = 4000


class I2CBus(Protocol):
    """The part of smbus2.SMBus the driver uses."""

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> None: ...
    def write_byte(self, i2c_addr: int, value: int) -> None: ...
    def read_byte(self, i2c_addr: int) -> int: ...
    def close(self) -> None: ...


def open_smbus(bus: int) -> I2CBus:
    from smbus2 import SMBus

    return SMBus(bus)


class LidarLiteDriver(BufferedDriver):
    """A LIDAR-Lite as a ``LidarDriver``; ``open_bus(bus_number)`` is smbus2.SMBus by default."""

    def __init__(self, bus: int = 1, address: int = ADDRESS, *, variant: Literal["v3", "v3hp"] = "v3",
                 schedule: PointingSchedule | None = None, fixed_direction: tuple[float, float] = (0.0, 0.0),
                 rate_hz: float = 500.0, bias_every: int = 100, check_every: int = 50,
                 sig_count: int = 0x80, read_mode: Literal["split", "auto_increment"] = "split",
                 busy_timeout_s: float = 0.02, max_range_m: float = 40.0,
                 open_bus: Callable[[int], I2CBus] = open_smbus,
                 backoff_s: tuple[float, float] = (0.05, 2.0), buffer_len: int = 1024) -> None:
        self.status = DriverStatus()
        self.bus_number = bus
        self.address = address
        self.variant = variant
        self.schedule = schedule
        self.fixed_direction = fixed_direction
        self.period_s = 1.0 / rate_hz
        self.bias_every = max(1, bias_every)
        self.check_every = max(1, check_every)
        self.sig_count = sig_count
        self.read_mode = read_mode
        self.busy_timeout_s = busy_timeout_s
        self.max_range_cm = max_range_m * 100.0
        self.open_bus = open_bus
        self.backoff_min_s, self.backoff_max_s = backoff_s
        self._errors = ErrorLog(self.status, "lidar.lidarlite")
        self._buffer = ReadingBuffer(self.status, buffer_len)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error_lock = threading.Lock()
        self.log = get_logger("lidar.lidarlite")

    # -- thread side -------------------------------------------------------------------
    def _error(self, loop: asyncio.AbstractEventLoop, kind: str, **details: object) -> None:
        with contextlib.suppress(RuntimeError):  # loop closed while we were stopping
            loop.call_soon_threadsafe(lambda: self._errors.error(kind, **details))

    def _configure(self, bus: I2CBus) -> None:
        bus.write_byte_data(self.address, REG_ACQ_COMMAND, CMD_RESET)
        time.sleep(0.022)  # reset takes ~22 ms (Garmin manual)
        bus.write_byte_data(self.address, REG_SIG_COUNT_VAL, self.sig_count)

    def _read_reg(self, bus: I2CBus, reg: int) -> int:
        bus.write_byte(self.address, reg)
        return bus.read_byte(self.address)

    def _read_distance_cm(self, bus: I2CBus) -> int:
        if self.read_mode == "auto_increment":
            from smbus2 import i2c_msg

            bus.write_byte(self.address, REG_DIST_AUTO_INC)
            msg = i2c_msg.read(self.address, 2)
            bus.i2c_rdwr(msg)  # type: ignore[attr-defined]
            hi, lo = list(msg)
        else:
            hi = self._read_reg(bus, REG_DIST_HIGH)
            lo = self._read_reg(bus, REG_DIST_LOW)
        return (hi << 8) | lo

    def _measure(self, bus: I2CBus, count: int) -> int | None:
        """One acquisition: the distance in cm, or None after a busy timeout."""
        cmd = CMD_MEASURE_BIAS if count % self.bias_every == 0 else CMD_MEASURE_NO_BIAS
        bus.write_byte_data(self.address, REG_ACQ_COMMAND, cmd)
        deadline = time.monotonic() + self.busy_timeout_s
        while self._read_reg(bus, REG_STATUS) & STATUS_BUSY:
            if time.monotonic() > deadline:
                return None
        return self._read_distance_cm(bus)

    def _run_thread(self, loop: asyncio.AbstractEventLoop) -> None:
        bus: I2CBus | None = None
        backoff = self.backoff_min_s
        count = 0
        failures = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                if bus is None:
                    fresh = self.open_bus(self.bus_number)
                    try:
                        self._configure(fresh)
                    except OSError:
                        with contextlib.suppress(Exception):
                            fresh.close()
                        raise
                    bus = fresh
                    count, failures, backoff = 0, 0, self.backoff_min_s
                    loop.call_soon_threadsafe(self._set_connected, True)
                if count and count % self.check_every == 0:
                    got = self._read_reg(bus, REG_SIG_COUNT_VAL)
                    if got != self.sig_count:
                        self._error(loop, "power_cycle", register=hex(REG_SIG_COUNT_VAL), found=got)
                        self._configure(bus)
                        count = 0
                cm = self._measure(bus, count)
                count += 1
                t = time.monotonic()
                if cm is None:
                    failures += 1
                    self._error(loop, "busy_timeout")
                    if failures >= 3:
                        self._configure(bus)
                        failures = 0
                else:
                    failures = 0
                    self._hand_over(loop, t, cm)
            except OSError as exc:  # NACK, bus gone, device unpowered
                failures += 1
                self._error(loop, "i2c_error", problem=str(exc))
                if failures >= 3 or bus is None:
                    if bus is not None:
                        with contextlib.suppress(Exception):
                            bus.close()
                    bus = None
                    loop.call_soon_threadsafe(self._set_connected, False)
                    self._stop.wait(backoff)
                    backoff = min(self.backoff_max_s, backoff * 2)
                continue
            except RuntimeError:  # the loop closed under us
                break
            next_t += self.period_s
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = time.monotonic()  # fell behind: do not burst to catch up
        if bus is not None:
            with contextlib.suppress(Exception):
                bus.close()

    def _hand_over(self, loop: asyncio.AbstractEventLoop, t: float, cm: int) -> None:
        if cm > 2 * RATED_MAX_CM:
            self._error(loop, "invalid_range", distance_cm=cm)
            return
        range_m = None if cm <= 1 or cm > self.max_range_cm else cm / 100.0
        az, el = self.fixed_direction
        aim = 0.0
        if self.schedule is not None:
            d = self.schedule.at(t)
            az, el, aim = d.azimuth_deg, d.elevation_deg, d.aim_deg
        loop.call_soon_threadsafe(self._buffer.put, Reading(t, az, el, range_m, 0.0, aim))

    # -- loop side ---------------------------------------------------------------------
    def _set_connected(self, connected: bool) -> None:
        if connected and not self.status.connected:
            self.status.connects += 1
        self.status.connected = connected

    def _start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        loop = asyncio.get_running_loop()
        self._thread = threading.Thread(target=self._run_thread, args=(loop,),
                                        name="lidarlite-i2c", daemon=True)
        self._thread.start()

    async def close(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            await asyncio.to_thread(thread.join, 1.0)
        self.status.connected = False
