"""A MAVLink relay on loopback UDP that counts what the companion sends its autopilot.

The autopilot (SITL's ``--serial0 udpclient:127.0.0.1:<tap.port>``) sends to the tap, the tap
forwards to the daemon's ``udpin`` port and the daemon's replies back to where the autopilot sent
from. Every packet passes unchanged; the tap only parses the companion's side to count message
types, so a test can act at a precise point of a protocol exchange on real ArduPlane, e.g. kill the
daemon once three items of a mission upload have gone out::

    with MavlinkTap(daemon_port) as tap, ArduPlaneSitl(..., port=tap.port) as sitl:
        ...  # the daemon connects to udpin://127.0.0.1:<daemon_port>
        tap.received["MISSION_ITEM_INT"]
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class MavlinkTap:
    """Relay between an autopilot sending to ``port`` and a daemon listening on ``daemon_port``."""

    def __init__(self, daemon_port: int) -> None:
        self.daemon_port = daemon_port
        self.received: Counter[str] = Counter()  # message types from the companion, as forwarded
        self._autopilot_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._autopilot_side.bind(("127.0.0.1", 0))
        self._daemon_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._daemon_side.bind(("127.0.0.1", 0))
        self.port = self._autopilot_side.getsockname()[1]
        self._autopilot_addr: tuple[str, int] | None = None
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pathguard-mavlink-tap", daemon=True)

    def start(self) -> MavlinkTap:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for s in (self._autopilot_side, self._daemon_side):
            s.close()

    def __enter__(self) -> MavlinkTap:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def count(self, kind: str) -> int:
        with self._lock:
            return self.received[kind]

    def _run(self) -> None:
        sockets = [self._autopilot_side, self._daemon_side]
        while not self._stop.is_set():
            ready, _, _ = select.select(sockets, [], [], 0.1)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                # A daemon not (yet) listening refuses the datagram: the autopilot's next one will do.
                with contextlib.suppress(OSError):
                    if s is self._autopilot_side:
                        self._autopilot_addr = addr
                        self._daemon_side.sendto(data, ("127.0.0.1", self.daemon_port))
                    elif self._autopilot_addr is not None:
                        self._count(data)
                        self._autopilot_side.sendto(data, self._autopilot_addr)

    def _count(self, data: bytes) -> None:
        try:
            messages = self._parser.parse_buffer(data) or []
        except mavlink.MAVError:
            return
        with self._lock:
            for msg in messages:
                self.received[msg.get_type()] += 1
