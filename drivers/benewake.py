"""Benewake TFmini / TFmini-S / TF-Luna over UART (115200 8N1 by default).

Data frame, 9 bytes (ArduPilot AP_RangeFinder_Benewake.cpp; TFmini-S manual 5.3; TF-Luna manual
Appendix I "9-byte/cm"):

    0x59 0x59 DIST_L DIST_H STRENGTH_L STRENGTH_H TEMP_L/MODE TEMP_H/SPARE CHECKSUM

distance in cm little-endian; CHECKSUM = low byte of the sum of bytes 0..7.

Special distances (not ranges):
- original TFmini: 0xFFFF when strength < 20 ("unreliable", TFmini manual 5.4); a clamp at 1200 cm
  when the target is beyond 12 m.
- TFmini-S (manual Table 8): -1 strength <= 100 (no usable return), -2 strength saturation
  (strength reads -1), -4 ambient light saturation.
- TF-Luna (manual 6.8 / Appendix I): Dist is set to 0 when Amp < 100; Amp == 65535 is
  overexposure and the distance is unreliable.
- any model: 0 and 0xFFFF are out-of-range codes; other values >= 0x8000 are impossible
  (ArduPilot treats dist >= 32768 cm as out of range).

Weak signal / out of range become ``range_m=None`` ("no return": nothing within range);
saturation and impossible values are invalid readings, counted by kind and not yielded.

Commands (TFmini-S manual 7.x, TFmini Plus manual 7.3): ``0x5A LEN ID PAYLOAD.. CHECKSUM``, LEN
the whole frame length, CHECKSUM the low byte of the sum of all bytes before it, multi-byte
values little-endian. Frame rate is ID 0x03 with a uint16 rate in Hz; the sensor answers with
the same frame, which is how we read it back. Valid rates are 1000/n Hz (TFmini-S) and
500/n Hz up to 250 Hz (TF-Luna manual 5.5). The original TFmini does not speak this command set:
it keeps its 100 Hz and the missing answer is counted (``config_no_reply``).
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Literal

from pathguard.drivers.base import DriverStatus, Reading, ReadingBuffer
from pathguard.drivers.error_log import ErrorLog
from pathguard.drivers.pointing import PointingSchedule
from pathguard.drivers.serial_link import SerialDriver, SerialLink
from pathguard.logs import get_logger

Model = Literal["tfmini", "tfmini-s", "tf-luna"]
MODELS: tuple[Model, ...] = ("tfmini", "tfmini-s", "tf-luna")

HEADER = 0x59
FRAME_LEN = 9
CMD_HEADER = 0x5A
CMD_MIN_LEN = 4  # header, len, id, checksum
CMD_MAX_LEN = 16  # longest reply we parse; longer LEN bytes are garbage
CMD_FRAME_RATE = 0x03

# Distance at or above which the model reports "beyond my range" (cm).
_CLAMP_CM: dict[str, int] = {"tfmini": 1200, "tfmini-s": 1200, "tf-luna": 900}
_MAX_RATE_HZ: dict[str, int] = {"tfmini": 100, "tfmini-s": 1000, "tf-luna": 250}
_RATE_BASE_HZ: dict[str, int] = {"tfmini": 1000, "tfmini-s": 1000, "tf-luna": 500}


@dataclass(frozen=True, slots=True)
class Measurement:
    """One decoded data frame: ``kind`` is 'range', 'no_return' or an error kind."""

    kind: str
    range_m: float | None
    strength: int


@dataclass(frozen=True, slots=True)
class CommandReply:
    command_id: int
    payload: bytes


def checksum(data: bytes | bytearray) -> int:
    return sum(data) & 0xFF


def encode_frame(dist_cm: int, strength: int = 1000, temp: int = 0) -> bytes:
    """A data frame as the sensor sends it (for emulators and tests); values wrap to 16 bits."""
    body = bytes((HEADER, HEADER, dist_cm & 0xFF, (dist_cm >> 8) & 0xFF, strength & 0xFF,
                  (strength >> 8) & 0xFF, temp & 0xFF, (temp >> 8) & 0xFF))
    return body + bytes((checksum(body),))


def encode_command(command_id: int, payload: bytes = b"") -> bytes:
    body = bytes((CMD_HEADER, len(payload) + 4, command_id)) + payload
    return body + bytes((checksum(body),))


def frame_rate_hz(model: Model, requested_hz: float) -> int:
    """The nearest rate the model accepts (base/n Hz, capped at its maximum)."""
    base, cap = _RATE_BASE_HZ[model], _MAX_RATE_HZ[model]
    n = max(1, round(base / max(1.0, requested_hz)))
    while base // n > cap:
        n += 1
    return base // n


def frame_rate_command(rate_hz: int) -> bytes:
    return encode_command(CMD_FRAME_RATE, int(rate_hz).to_bytes(2, "little"))


def classify(model: Model, dist: int, strength: int) -> Measurement:
    """What a frame's distance field means for this model."""
    if model == "tfmini-s" and dist >= 0x8000:
        signed = dist - 0x10000
        if signed == -1:
            return Measurement("no_return", None, strength)
        if signed == -2:
            return Measurement("strength_saturation", None, strength)
        if signed == -4:
            return Measurement("ambient_saturation", None, strength)
        return Measurement("invalid_range", None, strength)
    if model == "tf-luna" and strength == 0xFFFF:
        return Measurement("strength_saturation", None, strength)
    if dist in (0, 0xFFFF):
        return Measurement("no_return", None, strength)
    if dist >= 0x8000:
        return Measurement("invalid_range", None, strength)
    if dist >= _CLAMP_CM[model]:
        return Measurement("no_return", None, strength)
    return Measurement("range", dist / 100.0, strength)


class BenewakeParser:
    """Incremental: ``feed`` any slice of the byte stream, get back what completed.

    Resynchronises by dropping one byte after a bad checksum and scanning for the next header,
    so a corrupted frame costs that frame only. ``errors`` counts by kind: ``bad_checksum``
    (frames), ``garbage_bytes`` (bytes skipped while searching for a header).
    """

    def __init__(self, model: Model = "tfmini-s") -> None:
        if model not in MODELS:
            raise ValueError(f"unknown Benewake model {model!r}, expected one of {MODELS}")
        self.model = model
        self._buf = bytearray()
        self.errors: dict[str, int] = {}
        self.offset = 0  # stream offset of the first byte in the buffer (for error reports)

    def _count(self, kind: str, n: int = 1) -> None:
        self.errors[kind] = self.errors.get(kind, 0) + n

    def feed(self, data: bytes | bytearray) -> list[Measurement | CommandReply]:
        buf = self._buf
        buf += data
        out: list[Measurement | CommandReply] = []
        i, n = 0, len(buf)
        model = self.model
        while i < n:
            b0 = buf[i]
            if b0 == HEADER:
                if i + 1 >= n:
                    break
                if buf[i + 1] != HEADER:
                    self._count("garbage_bytes")
                    i += 1
                    continue
                if i + FRAME_LEN > n:
                    break
                if (sum(buf[i:i + 8]) & 0xFF) != buf[i + 8]:
                    self._count("bad_checksum")
                    i += 1
                    continue
                dist = buf[i + 2] | (buf[i + 3] << 8)
                strength = buf[i + 4] | (buf[i + 5] << 8)
                out.append(classify(model, dist, strength))
                i += FRAME_LEN
            elif b0 == CMD_HEADER:
                if i + 1 >= n:
                    break
                length = buf[i + 1]
                if not CMD_MIN_LEN <= length <= CMD_MAX_LEN:
                    self._count("garbage_bytes")
                    i += 1
                    continue
                if i + length > n:
                    break
                if (sum(buf[i:i + length - 1]) & 0xFF) != buf[i + length - 1]:
                    self._count("garbage_bytes")  # a 0x5A inside garbage, or a corrupt reply
                    i += 1
                    continue
                out.append(CommandReply(buf[i + 2], bytes(buf[i + 3:i + length - 1])))
                i += length
            else:
                # Skip to the next byte that could start something.
                j = i + 1
                while j < n and buf[j] != HEADER and buf[j] != CMD_HEADER:
                    j += 1
                self._count("garbage_bytes", j - i)
                i = j
        if i:
            del buf[:i]
            self.offset += i
        return out


class TFminiDriver(SerialDriver):
    """A Benewake UART LIDAR as a ``LidarDriver``.

    Each reading's direction comes from ``schedule`` (the motorized pointer) at the time its
    bytes arrived, or is ``fixed_direction`` (azimuth, elevation) for a fixed mount.
    """

    TASK_NAME = "tfmini-serial"

    def __init__(self, port: str, baud: int = 115200, *, model: Model = "tfmini-s",
                 rate_hz: float | None = None, schedule: PointingSchedule | None = None,
                 fixed_direction: tuple[float, float] = (0.0, 0.0), buffer_len: int = 1024,
                 reply_timeout_s: float = 0.1, config_attempts: int = 3) -> None:
        self.status = DriverStatus()
        self.model: Model = model
        self.parser = BenewakeParser(model)
        self.schedule = schedule
        self.fixed_direction = fixed_direction
        self.rate_hz = frame_rate_hz(model, rate_hz) if rate_hz else None
        self.configured_rate_hz: int | None = None
        self.reply_timeout_s = reply_timeout_s
        self.config_attempts = config_attempts
        self._errors = ErrorLog(self.status, "lidar.tfmini")
        self._buffer = ReadingBuffer(self.status, buffer_len)
        self._replies: dict[int, asyncio.Future[bytes]] = {}
        self.link = SerialLink(port, baud, self._on_data, self.status, self._errors,
                               on_connect=self._configure)
        self._task: asyncio.Task[None] | None = None
        self.log = get_logger("lidar.tfmini")

    async def _configure(self) -> None:
        if self.rate_hz is None:
            return
        loop = asyncio.get_running_loop()
        want = int(self.rate_hz).to_bytes(2, "little")
        for _ in range(self.config_attempts):
            reply = loop.create_future()
            self._replies[CMD_FRAME_RATE] = reply
            self.link.write(frame_rate_command(self.rate_hz))
            try:
                got = await asyncio.wait_for(reply, self.reply_timeout_s)
            except TimeoutError:
                self._errors.error("config_no_reply", command="frame_rate")
                continue
            finally:
                self._replies.pop(CMD_FRAME_RATE, None)
            if got == want:
                self.configured_rate_hz = self.rate_hz
                self.log.info("lidar_configured", model=self.model, rate_hz=self.rate_hz)
                return
            self._errors.error("config_mismatch", command="frame_rate", sent=want.hex(), got=got.hex())

    def _on_data(self, data: bytes, t: float) -> None:
        events = self._feed(data)
        schedule, put = self.schedule, self._buffer.put
        az, el = self.fixed_direction
        aim = 0.0
        if schedule is not None:
            d = schedule.at(t)
            az, el, aim = d.azimuth_deg, d.elevation_deg, d.aim_deg
        for ev in events:
            if isinstance(ev, CommandReply):
                fut = self._replies.get(ev.command_id)
                if fut is not None and not fut.done():
                    fut.set_result(ev.payload)
            elif ev.kind == "range" or ev.kind == "no_return":
                put(Reading(t, az, el, ev.range_m, float(ev.strength), aim))
            else:
                self._errors.error(ev.kind)

