"""Sockets for the simulated autopilot, addressed with pymavlink connection strings.

Like ArduPilot SITL behind MAVProxy, a vehicle sends to its configured ground station and also
answers every peer that has talked to it (a GCS beside pathguard is served too):
``udpout:HOST:PORT`` sends to HOST:PORT from an ephemeral port, ``udpin:HOST:PORT`` (or ``udp:``)
listens, ``tcpin:HOST:PORT`` accepts any number of TCP clients (SITL's own port 5760),
``tcp:HOST:PORT`` connects out. Every peer has its own parser, so one peer's garbage cannot
corrupt another peer's frames.
"""

from __future__ import annotations

import contextlib
import errno
import selectors
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_V1_MIN_FRAME = mavlink.HEADER_LEN_V1 + 2


def parse_url(url: str) -> tuple[str, str, int]:
    """``kind, host, port`` of a connection string; ValueError names what is wrong."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("udpout", "udpin", "udp", "tcpin", "tcp"):
        raise ValueError(f"unsupported MAVLink connection {url!r}: expected udpout:HOST:PORT, "
                         "udpin:HOST:PORT, tcpin:HOST:PORT or tcp:HOST:PORT")
    kind, host, port = parts
    try:
        port_n = int(port)
    except ValueError:
        raise ValueError(f"bad port in MAVLink connection {url!r}") from None
    if not 0 <= port_n <= 65535:
        raise ValueError(f"bad port in MAVLink connection {url!r}")
    return ("udpin" if kind == "udp" else kind), host or "0.0.0.0", port_n


def _new_parser() -> mavlink.MAVLink:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


def _reset(parser: mavlink.MAVLink) -> None:
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = _V1_MIN_FRAME


@dataclass
class Peer:
    key: object
    parser: mavlink.MAVLink = field(default_factory=_new_parser)
    sock: socket.socket | None = None  # TCP only


Receiver = Callable[[Peer, object], None]


def _source_socket(sock: socket.socket, local_host: str, target_port: int) -> socket.socket:
    """``sock`` bound to an ephemeral port that is not ``target_port``: the port a peer is told to listen on
    may have been free a moment ago (a test picks it, then closes its probe), and the kernel can hand the same
    one out again; a vehicle sending from it would take the listener's port (EADDRINUSE there) and talk to
    itself. The taken socket is held while binding again, so the next port differs."""
    held = []
    try:
        for _ in range(8):
            sock.bind((local_host, 0))
            if sock.getsockname()[1] != target_port:
                return sock
            held.append(sock)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.close()
        raise OSError(errno.EADDRINUSE, f"no ephemeral UDP port other than {target_port}")
    finally:
        for h in held:
            h.close()


class Transport:
    """Non-blocking sockets polled by the simulator loop (one thread)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.kind, host, port = parse_url(url)
        self._sel = selectors.DefaultSelector()
        self._peers: dict[object, Peer] = {}
        self._target: tuple[str, int] | None = None
        self._listen: socket.socket | None = None
        self._udp: socket.socket | None = None
        self._tcp_out: tuple[str, int] | None = None
        if self.kind in ("udpout", "udpin"):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if self.kind == "udpin":
                sock.bind((host, port))
            else:
                sock = _source_socket(sock, "0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1",
                                      port)
                self._target = (host, port)
            sock.setblocking(False)
            self._udp = sock
            self._sel.register(sock, selectors.EVENT_READ, "udp")
        elif self.kind == "tcpin":
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
            sock.listen(8)
            sock.setblocking(False)
            self._listen = sock
            self._sel.register(sock, selectors.EVENT_READ, "listen")
        else:
            self._tcp_out = (host, port)
        self.bytes_received = 0
        self.bytes_sent = 0

    @property
    def local_address(self) -> tuple[str, int] | None:
        sock = self._udp or self._listen
        return sock.getsockname() if sock is not None else None

    @property
    def peer_count(self) -> int:
        return len(self._peers)

    def poll(self, timeout_s: float, receive: Receiver) -> None:
        """Wait up to ``timeout_s`` for input and hand every decoded message to ``receive``."""
        if self._tcp_out is not None and not self._peers:
            self._try_connect()
        for key, _ in self._sel.select(timeout_s):
            if key.data == "udp":
                self._read_udp(receive)
            elif key.data == "listen":
                self._accept()
            else:
                self._read_tcp(key.data, receive)

    def send(self, buf: bytes) -> None:
        """Send one packed frame to the ground station and every known peer."""
        if self._udp is not None:
            targets = set(self._peers)
            if self._target is not None:
                targets.add(self._target)
            for addr in targets:
                with contextlib.suppress(OSError):
                    self._udp.sendto(buf, addr)
                    self.bytes_sent += len(buf)
            return
        for peer in list(self._peers.values()):
            try:
                assert peer.sock is not None
                peer.sock.send(buf)
                self.bytes_sent += len(buf)
            except BlockingIOError:
                pass  # a slow TCP client loses frames rather than stalling the vehicle
            except OSError:
                self._drop(peer)

    def close(self) -> None:
        for peer in list(self._peers.values()):
            self._drop(peer)
        for sock in (self._udp, self._listen):
            if sock is not None:
                with contextlib.suppress(Exception):
                    self._sel.unregister(sock)
                sock.close()
        self._sel.close()

    # -- internals ---------------------------------------------------------------------------

    def _read_udp(self, receive: Receiver) -> None:
        assert self._udp is not None
        for _ in range(256):
            try:
                data, addr = self._udp.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # ICMP port unreachable from a GCS that is not listening yet
            self.bytes_received += len(data)
            peer = self._peers.get(addr)
            if peer is None:
                peer = self._peers[addr] = Peer(addr)
            # A datagram carries whole frames: a bad one must not swallow the next datagram.
            _reset(peer.parser)
            self._feed(peer, data, receive)

    def _accept(self) -> None:
        assert self._listen is not None
        try:
            sock, addr = self._listen.accept()
        except OSError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        peer = self._peers[addr] = Peer(addr, sock=sock)
        self._sel.register(sock, selectors.EVENT_READ, peer)

    def _try_connect(self) -> None:
        assert self._tcp_out is not None
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.settimeout(0.05)
        try:
            sock.connect(self._tcp_out)
        except OSError:
            sock.close()
            return
        sock.setblocking(False)
        peer = self._peers[self._tcp_out] = Peer(self._tcp_out, sock=sock)
        self._sel.register(sock, selectors.EVENT_READ, peer)

    def _read_tcp(self, peer: Peer, receive: Receiver) -> None:
        assert peer.sock is not None
        try:
            data = peer.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            if exc.errno != errno.EAGAIN:
                self._drop(peer)
            return
        if not data:
            self._drop(peer)
            return
        self.bytes_received += len(data)
        self._feed(peer, data, receive)

    def _feed(self, peer: Peer, data: bytes, receive: Receiver) -> None:
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except Exception as exc:  # the parser must never take the vehicle down
            _reset(peer.parser)
            msgs = [mavlink.MAVLink_bad_data(bytearray(data[:16]), f"parser error: {exc}")]
        for msg in msgs:
            receive(peer, msg)

    def _drop(self, peer: Peer) -> None:
        self._peers.pop(peer.key, None)
        if peer.sock is not None:
            with contextlib.suppress(Exception):
                self._sel.unregister(peer.sock)
            peer.sock.close()
