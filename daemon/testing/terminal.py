"""A command on a real pseudo-terminal, and the rows a terminal would show for what it wrote.

``run_on_pty(argv)`` gives the child a pty as stdin, stdout and stderr (a window ``columns`` wide),
reads everything it writes, and returns it with the exit code; ``replay(text)`` applies carriage
return, erase-row (ESC[2K) and newline as a terminal does, and collects any other escape sequence.
"""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import signal
import struct
import subprocess
import termios
import time
from collections.abc import Callable
from dataclasses import dataclass

STOP_GRACE_S = 15.0
STATUS = re.compile(r"^t +[\d.]+ s \| ")  # where pathguard's status line starts


@dataclass
class Terminal:
    rows: list[str]  # every row the terminal showed, in order (scrolled-off ones included)
    status_drawn: list[str]  # every status line drawn, in order
    unknown_escapes: list[str]


def replay(data: str) -> Terminal:
    rows: list[str] = []
    row: list[str] = []
    col = 0
    drawn: list[str] = []
    unknown: list[str] = []
    i = 0
    while i < len(data):
        ch = data[i]
        if data.startswith("\x1b[2K", i):
            row, i = [], i + 4
            continue
        if ch == "\x1b":
            m = re.match(r"\x1b\[[0-9;?]*[A-Za-z]", data[i:])
            unknown.append(m.group(0) if m else data[i:i + 3])
            i += len(m.group(0)) if m else 1
            continue
        if ch == "\r":
            text = "".join(row)
            if STATUS.match(text):
                drawn.append(text)
            col = 0
        elif ch == "\n":
            rows.append("".join(row))
            row, col = [], 0
        else:
            if col < len(row):
                row[col] = ch
            else:
                row.append(ch)
            col += 1
        i += 1
    if row:
        rows.append("".join(row))
    return Terminal(rows=rows, status_drawn=drawn, unknown_escapes=unknown)


@dataclass
class PtyRun:
    exit_code: int
    output: str

    @property
    def terminal(self) -> Terminal:
        return replay(self.output)


def run_on_pty(argv: list[str], *, columns: int = 160, timeout_s: float = 150.0, env: dict[str, str] | None = None,
               cwd: str | None = None, stop_when: Callable[[str], bool] | None = None) -> PtyRun:
    """Run ``argv`` on a pty until it exits; with ``stop_when``, SIGTERM it once the output so far satisfies it
    (and after ``timeout_s`` in any case)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 48, columns, 0, 0))
    env = {k: v for k, v in (env if env is not None else os.environ).items() if k not in ("COLUMNS", "LINES")}
    proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave, env=env, cwd=cwd, close_fds=True,
                            start_new_session=True)
    os.close(slave)
    chunks: list[bytes] = []
    deadline = time.monotonic() + timeout_s
    stopped_at: float | None = None
    try:
        while stopped_at is None or time.monotonic() < stopped_at + STOP_GRACE_S:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: every holder of the slave has closed it
                    break
                if not data:
                    break
                chunks.append(data)
            out_of_time = time.monotonic() > deadline  # then it is asked to stop, as a person would
            if stopped_at is None and (out_of_time or (stop_when is not None and stop_when(
                    b"".join(chunks).decode("utf-8", "replace")))):
                proc.send_signal(signal.SIGTERM)
                stopped_at = time.monotonic()
        code = proc.wait(timeout=STOP_GRACE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        os.close(master)
    return PtyRun(exit_code=code, output=b"".join(chunks).decode("utf-8", errors="replace"))
