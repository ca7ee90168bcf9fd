"""systemd's end of ``$NOTIFY_SOCKET``, for tests of a service that speaks sd_notify.

``NotifyListener`` binds an AF_UNIX datagram socket (a path in a short temporary folder, or an
abstract name), reads it on a thread and stamps each datagram with its arrival time::

    with NotifyListener() as notify:
        proc = subprocess.Popen(["pathguard", "run"], env={**os.environ, "NOTIFY_SOCKET": notify.env_value})
        t_ready, message = notify.wait_for("READY=1", timeout_s=30)
"""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

POLL_S = 0.02


class NotifyListener:
    """Receives notifications like systemd does: ``stamped()`` gives (monotonic time, datagram) pairs."""

    def __init__(self, *, abstract: bool = False) -> None:
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._dir: Path | None = None
        self.path: Path | None = None
        if abstract:
            name = f"pathguard-notify-{os.getpid()}-{id(self)}"
            self._sock.bind("\0" + name)
            self.env_value = "@" + name
        else:
            # A short folder: AF_UNIX paths are limited to 107 bytes, and test folders can be longer.
            self._dir = Path(tempfile.mkdtemp(prefix="pg-notify-", dir="/tmp"))
            self.path = self._dir / "notify"
            self._sock.bind(str(self.path))
            self.env_value = str(self.path)
        self._sock.settimeout(0.05)
        self._received: list[tuple[float, str]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, name="notify-listener", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            with self._lock:
                self._received.append((time.monotonic(), data.decode(errors="replace")))

    def stamped(self) -> list[tuple[float, str]]:
        with self._lock:
            return list(self._received)

    def messages(self) -> list[str]:
        return [m for _, m in self.stamped()]

    def times_of(self, line: str) -> list[float]:
        """When each datagram holding the exact line ``line`` (e.g. ``WATCHDOG=1``) arrived."""
        return [t for t, m in self.stamped() if line in m.split("\n")]

    def wait_for(self, line: str, timeout_s: float, after: float = 0.0) -> tuple[float, str]:
        """The first datagram after ``after`` holding the line ``line`` (an exact ``KEY=value`` or a
        prefix); AssertionError with the last datagrams if none comes within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            for t, m in self.stamped():
                if t > after and any(part == line or part.startswith(line) for part in m.split("\n")):
                    return t, m
            if time.monotonic() >= deadline:
                raise AssertionError(f"no {line!r} within {timeout_s} s; got {self.messages()[-10:]}")
            time.sleep(POLL_S)

    def wait_count(self, count: int, timeout_s: float = 5.0) -> list[str]:
        """The datagrams once ``count`` have arrived (or all there are after ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        while len(self.stamped()) < count and time.monotonic() < deadline:
            time.sleep(POLL_S / 2)
        return self.messages()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> NotifyListener:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
