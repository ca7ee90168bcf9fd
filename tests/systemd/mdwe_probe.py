"""Run numpy and MAVSDK under the seccomp rules systemd installs for MemoryDenyWriteExecute=yes.

The rules mirror systemd's seccomp_memory_deny_write_execute() (src/shared/seccomp-util.c):
EPERM for mmap with PROT_WRITE|PROT_EXEC, for mprotect/pkey_mprotect adding PROT_EXEC and for
shmat with SHM_EXEC. Prints one JSON object; exit 3 when libseccomp is missing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import json
import socket
import sys
import threading
import time

PROT_WRITE, PROT_EXEC, SHM_EXEC = 0x2, 0x4, 0o100000
SCMP_ACT_ALLOW, SCMP_CMP_MASKED_EQ = 0x7FFF0000, 7
PR_SET_NO_NEW_PRIVS = 38


class ArgCmp(ctypes.Structure):
    _fields_ = [("arg", ctypes.c_uint), ("op", ctypes.c_int), ("datum_a", ctypes.c_uint64),
                ("datum_b", ctypes.c_uint64)]


def libseccomp() -> ctypes.CDLL:
    """libseccomp with the prototypes both probes use; exit 3 when it is not installed."""
    name = ctypes.util.find_library("seccomp")
    if name is None:
        sys.exit(3)
    lib = ctypes.CDLL(name)
    lib.seccomp_init.restype = ctypes.c_void_p
    lib.seccomp_init.argtypes = [ctypes.c_uint32]
    lib.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]
    lib.seccomp_load.argtypes = [ctypes.c_void_p]
    return lib


def deny_write_execute() -> None:
    lib = libseccomp()
    lib.seccomp_rule_add_exact_array.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint,
                                                 ctypes.POINTER(ArgCmp)]
    lib.seccomp_load.argtypes = [ctypes.c_void_p]
    ctx = lib.seccomp_init(SCMP_ACT_ALLOW)
    eperm = 0x00050000 | errno.EPERM
    for syscall, mask in (("mmap", PROT_EXEC | PROT_WRITE), ("mprotect", PROT_EXEC),
                          ("pkey_mprotect", PROT_EXEC), ("shmat", SHM_EXEC)):
        nr = lib.seccomp_syscall_resolve_name(syscall.encode())
        arg = (ArgCmp * 1)(ArgCmp(2, SCMP_CMP_MASKED_EQ, mask, mask))
        if lib.seccomp_rule_add_exact_array(ctx, eperm, nr, 1, arg) != 0:
            raise SystemExit(f"seccomp rule for {syscall} failed")
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0)
    if lib.seccomp_load(ctx) != 0:
        raise SystemExit("seccomp_load failed")


def wx_mmap_errno() -> int:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.mmap.restype = ctypes.c_void_p
    libc.mmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_long]
    ptr = libc.mmap(None, 4096, 0x1 | PROT_WRITE | PROT_EXEC, 0x22, -1, 0)  # MAP_PRIVATE|MAP_ANONYMOUS
    return ctypes.get_errno() if ptr in (None, ctypes.c_void_p(-1).value) else 0


def mavsdk_finds_autopilot() -> bool:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from pymavlink import mavutil

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    stop = threading.Event()

    def heartbeats() -> None:
        out = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        while not stop.is_set():
            out.mav.heartbeat_send(1, 3, 0, 0, 4)  # MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA
            time.sleep(0.1)

    threading.Thread(target=heartbeats, daemon=True).start()
    try:
        return sdk.first_autopilot(timeout_s=10.0) is not None
    finally:
        stop.set()


def main() -> None:
    deny_write_execute()
    import numpy as np

    callback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int)(lambda x: x + 1)
    result = {"wx_mmap_errno": wx_mmap_errno(), "numpy": float(np.linalg.inv(np.eye(3) * 2.0).sum()),
              "ctypes_callback": callback(41), "mavsdk_autopilot_found": mavsdk_finds_autopilot()}
    sys.stdout.write(json.dumps(result) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
