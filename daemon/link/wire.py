"""One link, two speakers: MAVSDK (on ``raw://``) and pymavlink share the port pathguard owns.

Which ids each message carries (``autopilot.system_id``/``component_id``/``gcs_system_id``):

* companion ids (default 1/195): everything MAVSDK sends — its HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER,
  MAV_AUTOPILOT_INVALID), the mission protocol, COMMAND_LONG/COMMAND_INT, SET_MESSAGE_INTERVAL — and
  what pymavlink sends for us: STATUSTEXT, DISTANCE_SENSOR, REQUEST_DATA_STREAM.
* GCS system id (default 255, component = our component id): RC_CHANNELS_OVERRIDE only, because
  ArduPilot ignores overrides from any other system (GCS_Common.cpp ``handle_rc_channels_override``).
  Nothing else is ever sent as the GCS — above all no HEARTBEAT, which would hide a real GCS link
  loss from ArduPilot's GCS failsafe.

Received bytes go to MAVSDK untouched and are also parsed here (on the reader thread) for the few
messages MAVSDK does not expose: HEARTBEAT custom_mode, MISSION_ITEM_REACHED, MISSION_ACK errors.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.link.transport import Endpoint, Transport, open_transport

MessageHandler = Callable[[Any], None]
ByteTap = Callable[[bytes, bool], None]  # (one whole MAVLink frame, incoming)

# Parsed on the reader thread and handed to the event loop; everything else only feeds MAVSDK.
_DISPATCHED = frozenset({
    "HEARTBEAT", "MISSION_CURRENT", "MISSION_ITEM_REACHED", "MISSION_ACK", "MISSION_REQUEST",
    "MISSION_REQUEST_INT", "MISSION_COUNT", "MISSION_ITEM_INT", "STATUSTEXT", "COMMAND_ACK", "AUTOPILOT_VERSION",
    "GLOBAL_POSITION_INT", "PARAM_VALUE",
})


def valid_fields(msg: Any) -> bool:
    """Is a decoded message physically possible? A frame can pass its CRC and still carry nonsense."""
    kind = msg.get_type()
    if kind == "GLOBAL_POSITION_INT":
        return abs(msg.lat) <= 900_000_000 and abs(msg.lon) <= 1_800_000_000
    if kind == "HEARTBEAT":
        return msg.custom_mode < 1000
    return True


class Wire:
    """Owns the transport; feeds MAVSDK; parses; sends pymavlink messages with chosen source ids."""

    def __init__(self, endpoint: Endpoint, *, system_id: int, component_id: int, gcs_system_id: int,
                 autopilot_system_id: int | None = None) -> None:
        self.endpoint = endpoint
        self._companion = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._gcs = mavlink.MAVLink(None, srcSystem=gcs_system_id, srcComponent=component_id)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._own = {(system_id, component_id), (gcs_system_id, component_id)}
        self.autopilot_system_id = autopilot_system_id
        self._handlers: dict[str, list[MessageHandler]] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._sdk: Any = None
        self._transport: Transport | None = None
        self._pack_lock = threading.Lock()
        self.taps: list[ByteTap] = []  # e.g. a tlog writer; called on transport/MAVSDK threads
        self.counts: Counter[str] = Counter()
        self.last_heartbeat_monotonic: float | None = None
        self.last_rx_monotonic: float | None = None
        self.sent_monotonic: dict[int, float] = {}  # message id -> when its last packet hit the transport

    # lifecycle ---------------------------------------------------------------------------
    def start(self, loop: asyncio.AbstractEventLoop, sdk: Any) -> None:
        """Open the port; ``sdk`` is the raw mavsdk.Mavsdk with a ``raw://`` connection."""
        self._loop = loop
        self._sdk = sdk
        self._transport = open_transport(self.endpoint, self._on_bytes)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
        self._sdk = None

    def from_mavsdk(self, data: bytes) -> None:
        """MAVSDK's outgoing bytes (called on a MAVSDK thread)."""
        if self._transport is not None:
            self._transport.send(data)
            self._note_sent(data)

    def _note_sent(self, data: bytes) -> None:
        """Stamp the message ids in outgoing bytes ("on the wire" is when the transport took them) and hand
        each frame to the taps. Outgoing bytes are whole frames packed here or by MAVSDK: cut by length."""
        now, i, n = time.monotonic(), 0, len(data)
        while i + 6 <= n:
            if data[i] == 0xFD and i + 10 <= n:  # MAVLink 2: id in bytes 7..9, 12 bytes framing (+13 signed)
                self.sent_monotonic[data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16] = now
                end = i + 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
            elif data[i] == 0xFE:  # MAVLink 1: id in byte 5, 8 bytes framing
                self.sent_monotonic[data[i + 5]] = now
                end = i + 8 + data[i + 1]
            else:
                return
            if self.taps:
                self._tap(data[i:end], False)
            i = end

    def _tap(self, frame: bytes, incoming: bool) -> None:
        for tap in self.taps:
            try:
                tap(frame, incoming)
            except Exception:  # a broken recorder must not break the link
                self.taps.remove(tap)

    def on(self, msg_type: str, handler: MessageHandler) -> None:
        """Call ``handler(msg)`` on the event loop for each ``msg_type`` from the autopilot's system."""
        self._handlers.setdefault(msg_type, []).append(handler)

    # receive -------------------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        sdk = self._sdk
        if sdk is not None:
            sdk.pass_received_raw_bytes(data)
        now = time.monotonic()
        self.last_rx_monotonic = now
        try:
            msgs = self._parser.parse_buffer(data) or []
        except mavlink.MAVError:
            return
        for msg in msgs:
            kind = msg.get_type()
            if self.taps and kind != "BAD_DATA":
                self._tap(msg.get_msgbuf(), True)  # the frames this one parse found: a tap never parses again
            if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
                self.counts["BAD_DATA" if kind == "BAD_DATA" else "UNKNOWN"] += 1  # counted, never acted on
                continue
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if src in self._own:
                continue
            if not valid_fields(msg):
                self.counts["INVALID"] += 1
                continue
            self.counts[kind] += 1
            if kind == "HEARTBEAT" and self.is_autopilot_heartbeat(msg):
                self.last_heartbeat_monotonic = now
            if kind in _DISPATCHED and self._handlers.get(kind) and self._loop is not None:
                try:
                    self._loop.call_soon_threadsafe(self._dispatch, kind, msg)
                except RuntimeError:
                    return  # loop closed during shutdown

    def is_autopilot_heartbeat(self, msg: Any) -> bool:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.type in (
                mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
            return False
        return self.autopilot_system_id is None or msg.get_srcSystem() == self.autopilot_system_id

    def _dispatch(self, kind: str, msg: Any) -> None:
        for handler in self._handlers.get(kind, ()):
            handler(msg)

    # send ----------------------------------------------------------------------------------
    def send(self, msg: Any, *, as_gcs: bool = False) -> None:
        """Send a pymavlink message as the companion (default) or, for RC overrides only, as the GCS."""
        if as_gcs and msg.get_type() != "RC_CHANNELS_OVERRIDE":
            raise ValueError(f"only RC_CHANNELS_OVERRIDE is sent as the GCS system id, not {msg.get_type()}")
        if msg.get_type() == "HEARTBEAT":
            raise ValueError("MAVSDK sends the companion HEARTBEAT; pathguard sends none of its own")
        if self._transport is None:
            return
        mav = self._gcs if as_gcs else self._companion
        with self._pack_lock:  # one sequence counter per source
            data = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256
        self._transport.send(data)
        self._note_sent(data)

    @property
    def companion(self) -> mavlink.MAVLink:
        return self._companion

    def heartbeat_age_s(self) -> float:
        last = self.last_heartbeat_monotonic
        return float("inf") if last is None else time.monotonic() - last
