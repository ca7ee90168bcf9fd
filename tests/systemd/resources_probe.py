"""Start the planner worker under seccomp rules that fail the given system calls with EPERM, as
systemd's SystemCallFilter with SystemCallErrorNumber=EPERM does, and print what became of its
niceness. argv[1]: a JSON list of system call names. Exit 3 when libseccomp is missing."""

from __future__ import annotations

import asyncio
import ctypes
import errno
import json
import os
import sys

from mdwe_probe import libseccomp  # beside this file: the probes run as scripts

SCMP_ACT_ALLOW = 0x7FFF0000
PR_SET_NO_NEW_PRIVS = 38


def deny(syscalls: list[str]) -> None:
    lib = libseccomp()
    lib.seccomp_rule_add.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint]
    ctx = lib.seccomp_init(SCMP_ACT_ALLOW)
    for syscall in syscalls:
        nr = lib.seccomp_syscall_resolve_name(syscall.encode())
        if nr < 0:
            continue  # not a system call of this architecture (systemd skips those too)
        if lib.seccomp_rule_add(ctx, 0x00050000 | errno.EPERM, nr, 0) != 0:
            raise SystemExit(f"seccomp rule for {syscall} failed")
    ctypes.CDLL(None).prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0)
    if lib.seccomp_load(ctx) != 0:
        raise SystemExit("seccomp_load failed")


async def worker_niceness() -> dict:
    from pathguard.planning.worker import PlannerWorker

    async with PlannerWorker(margin_s=2.0) as worker:
        return {"daemon_nice": os.getpriority(os.PRIO_PROCESS, 0),
                "worker_nice": os.getpriority(os.PRIO_PROCESS, worker.pid), "nice_error": worker.nice_error}


if __name__ == "__main__":
    deny(json.loads(sys.argv[1]))
    sys.stdout.write(json.dumps(asyncio.run(worker_niceness())) + "\n")
