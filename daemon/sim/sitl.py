"""ArduPlane SITL as a managed process: ArduPilot's own firmware, for tests and for users.

``ArduPlaneSitl`` starts the ``arduplane`` binary in a temporary directory of its own, on an instance
whose ports are free, with fresh parameters (``-w``), the defaults file beside the binary plus the
given extra parameters, a Home and heading, and a speedup. SERIAL0 sends MAVLink to a UDP port the
daemon listens on (``url``); SERIAL1 goes to a second port that this class listens on itself, to
wait for HEARTBEAT and a valid Home, read the flight's ground truth and set parameters, without
touching the daemon's link. The process is always ended by its pid::

    async with ArduPlaneSitl(home=(-35.36, 149.16, 584.0), heading_deg=54.5, speedup=5) as sitl:
        ...  # fly against sitl.url

``find_sitl_binary()`` looks at ``PATHGUARD_SITL_BIN``, then ``../shared/sitl/arduplane`` beside
the project; tests skip with its reason when there is none.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.logs import get_logger

log = get_logger("sitl")

ENV_BIN = "PATHGUARD_SITL_BIN"
PROJECT_SITL = Path(__file__).resolve().parents[2].parent / "shared" / "sitl" / "arduplane"
BOOT_TIMEOUT_S = 20.0  # wall seconds to the first HEARTBEAT
HOME_TIMEOUT_SIM_S = 90.0  # simulated seconds to a valid Home (ArduPlane: ~20 s after boot)
STOP_TIMEOUT_S = 5.0
MONITOR_SYSID = 254  # our SERIAL1 listener: not the GCS id (255), not the companion's
PARAM_TIMEOUT_S = 2.0


class SitlError(RuntimeError):
    """SITL could not be started or did not become ready; the message names what and where."""


def find_sitl_binary() -> tuple[Path | None, str]:
    """The ArduPlane SITL binary to use and, when there is none, why."""
    env = os.environ.get(ENV_BIN, "")
    if env:
        path = Path(env).expanduser()
        if path.is_file() and os.access(path, os.X_OK):
            return path, ""
        return None, f"{ENV_BIN}={env} is not an executable file"
    if PROJECT_SITL.is_file() and os.access(PROJECT_SITL, os.X_OK):
        return PROJECT_SITL, ""
    return None, f"no ArduPlane SITL binary: set {ENV_BIN} or place it at {PROJECT_SITL}"


def _port_free(kind: int, port: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(start: int = 10, stop: int = 200) -> int:
    """An instance number whose TCP serial ports (5760 + 10 N ..) and RC input port (5501 + 10 N) are free."""
    for n in range(start, stop):
        tcp = [5760 + 10 * n + k for k in range(4)]
        if all(_port_free(socket.SOCK_STREAM, p) for p in tcp) and _port_free(socket.SOCK_DGRAM, 5501 + 10 * n):
            return n
    raise SitlError(f"no free SITL instance between {start} and {stop}")


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct free loopback UDP ports (all held open while choosing, so none repeats)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


@dataclass(frozen=True)
class Truth:
    """The SITL aircraft as its own SERIAL1 reports it (GLOBAL_POSITION_INT, ATTITUDE, SYSTEM_TIME)."""

    time_boot_s: float
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    heading_deg: float
    yaw_deg: float
    groundspeed_m_s: float


MONITOR_QUIET = {f"SR1_{group}": 0.0 for group in ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION",
                                                      "EXTRA1", "EXTRA2", "EXTRA3", "PARAMS", "ADSB")}


class ArduPlaneSitl:
    """One ArduPlane SITL process; ``start()``/``stop()``, or ``with``/``async with``."""

    def __init__(self, *, binary: str | Path | None = None, home: tuple[float, float, float] = (
                 -35.363261, 149.165230, 584.0), heading_deg: float = 0.0, speedup: float = 1.0,
                 params: Mapping[str, float] | None = None, defaults: str | Path | None = None,
                 instance: int | None = None, port: int | None = None, workdir: str | Path | None = None,
                 model: str = "plane", keep_workdir: bool = False) -> None:
        if binary is None:
            found, why = find_sitl_binary()
            if found is None:
                raise SitlError(why)
            binary = found
        self.binary = Path(binary)
        self.defaults = Path(defaults) if defaults else self.binary.parent / "plane.parm"
        self.home = home
        self.heading_deg = heading_deg
        self.speedup = speedup
        self.params = dict(params or {})
        self.instance = instance
        self.port = port
        self.monitor_port: int | None = None
        self.model = model
        self._workdir_arg = Path(workdir) if workdir else None
        self.keep_workdir = keep_workdir
        self.workdir: Path | None = None
        self.proc: subprocess.Popen | None = None
        self._log_file: Any = None
        self._conn: Any = None
        self._lock = threading.Lock()
        self._latest: dict[str, Any] = {}
        self._waiters: dict[str, threading.Event] = {}
        self._reader: threading.Thread | None = None
        self._stopping = threading.Event()
        self.statustexts: list[str] = []
        self.boot_wall_s = math.nan
        self.home_wall_s = math.nan

    # ------------------------------------------------------------------ lifecycle
    @property
    def url(self) -> str:
        """Where the daemon connects (MAVSDK URL): SITL's SERIAL0 sends there."""
        return f"udpin://127.0.0.1:{self.port}"

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def command(self) -> list[str]:
        extra = self.workdir / "extra.parm"
        # The monitor link asks for the few messages it reads (_request_streams); SERIAL1's default stream
        # rates would send it some twenty more, each parsed in Python beside the daemon.
        extra.write_text("".join(f"{k} {v:g}\n" for k, v in {**MONITOR_QUIET, **self.params}.items()))
        defaults = f"{self.defaults},{extra}"
        lat, lon, alt = self.home
        return [str(self.binary), "--model", self.model, "--speedup", f"{self.speedup:g}", "-w",
                "-I", str(self.instance), "--defaults", defaults,
                "--home", f"{lat:.7f},{lon:.7f},{alt:.2f},{self.heading_deg % 360.0:.1f}",
                "--serial0", f"udpclient:127.0.0.1:{self.port}",
                "--serial1", f"udpclient:127.0.0.1:{self.monitor_port}"]

    def start(self) -> ArduPlaneSitl:
        """Start the process and wait (wall time) for HEARTBEAT, then (simulated time) for a valid Home."""
        if self.proc is not None:
            raise SitlError("start(): already started")
        if not self.defaults.is_file():
            raise SitlError(f"defaults file not found: {self.defaults}")
        self.workdir = self._workdir_arg or Path(tempfile.mkdtemp(prefix="pathguard-sitl-"))
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.instance = self.instance if self.instance is not None else free_instance()
        ports = free_udp_ports(2)
        self.port = self.port or next(p for p in ports if p != self.monitor_port)
        self.monitor_port = next(p for p in ports if p != self.port)
        # Listen before SITL starts: its first packets (and boot messages) are not lost.
        self._conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.monitor_port}", dialect="ardupilotmega",
                                                source_system=MONITOR_SYSID,
                                                source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
        cmd = self.command()
        self._log_file = (self.workdir / "sitl.log").open("w")
        t0 = time.monotonic()
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, stdout=self._log_file, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        log.info("sitl_started", pid=self.proc.pid, instance=self.instance, port=self.port, speedup=self.speedup,
                 workdir=str(self.workdir), params=self.params)
        self._reader = threading.Thread(target=self._read, name="pathguard-sitl-monitor", daemon=True)
        self._reader.start()
        try:
            if not self._wait_message("HEARTBEAT", BOOT_TIMEOUT_S):
                raise SitlError(f"no HEARTBEAT from SITL within {BOOT_TIMEOUT_S:g} s ({self._log_tail()})")
            self.boot_wall_s = time.monotonic() - t0
            self._request_streams()
            self._wait_home(HOME_TIMEOUT_SIM_S / self.speedup + 10.0)
            self.home_wall_s = time.monotonic() - t0
            log.info("sitl_ready", boot_wall_s=round(self.boot_wall_s, 2), home_wall_s=round(self.home_wall_s, 2))
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """End the process by its pid (SIGTERM, then SIGKILL) and close the listener."""
        self._stopping.set()
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(STOP_TIMEOUT_S)
        if self._reader is not None:
            self._reader.join(2.0)
        if self._conn is not None:
            with contextlib.suppress(Exception):
                self._conn.close()
            self._conn = None
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        if self.workdir is not None and not self.keep_workdir and self._workdir_arg is None:
            shutil.rmtree(self.workdir, ignore_errors=True)
        if proc is not None:
            log.info("sitl_stopped", pid=proc.pid, returncode=proc.returncode)

    def __enter__(self) -> ArduPlaneSitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    async def __aenter__(self) -> ArduPlaneSitl:
        await asyncio.to_thread(self.start)
        return self

    async def __aexit__(self, *exc: object) -> None:
        await asyncio.to_thread(self.stop)

    @classmethod
    def for_scenario(cls, scenario: Any, *, speedup: float = 1.0, params: Mapping[str, float] | None = None,
                     vehicle: bool = True, **kwargs: Any) -> ArduPlaneSitl:
        """SITL at the scenario's Home, pointing along its takeoff heading, with its [vehicle] and [wind]
        as parameters (``vehicle=False``: the defaults file's own aircraft, e.g. plane.parm at 22 m/s)."""
        merged = {**(scenario.vehicle.param_overrides() if vehicle else {}), **scenario.wind.sitl_params(),
                  **(params or {})}
        return cls(home=scenario.home.as_tuple(), heading_deg=scenario.initial_heading_deg(), speedup=speedup,
                   params=merged, **kwargs)

    # ------------------------------------------------------------------ monitor link
    def _read(self) -> None:
        conn = self._conn
        while not self._stopping.is_set():
            try:
                msg = conn.recv_match(blocking=True, timeout=0.2)
            except (OSError, ValueError):
                if self._stopping.is_set():
                    return
                time.sleep(0.05)
                continue
            if msg is None:
                continue
            kind = msg.get_type()
            # ArduPilot routes other components' traffic (the daemon's HEARTBEAT, ...) to this link too.
            if kind == "BAD_DATA" or msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
                continue
            with self._lock:
                self._latest[kind] = msg
                if kind == "STATUSTEXT":
                    self.statustexts.append(msg.text)
                waiter = self._waiters.get(kind)
            if waiter is not None:
                waiter.set()

    def latest(self, kind: str) -> Any:
        with self._lock:
            return self._latest.get(kind)

    def _wait_message(self, kind: str, timeout_s: float) -> Any:
        with self._lock:
            event = self._waiters.setdefault(kind, threading.Event())
            event.clear()
            have = self._latest.get(kind)
        if have is not None:
            return have
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc is None or self.proc.poll() is not None:
                raise SitlError(f"SITL exited with code {self.proc.returncode if self.proc else '?'} "
                                f"({self._log_tail()})")
            if event.wait(0.1):
                return self.latest(kind)
        return None

    def _send(self, msg: Any) -> None:
        with self._lock:
            self._conn.mav.send(msg)

    def _request_streams(self) -> None:
        for msg_id, hz in ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10.0), (mavlink.MAVLINK_MSG_ID_ATTITUDE, 10.0),
                           (mavlink.MAVLINK_MSG_ID_VFR_HUD, 5.0), (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 5.0),
                           (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 5.0),
                           (mavlink.MAVLINK_MSG_ID_HOME_POSITION, 1.0)):
            self._send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                                            1e6 / hz, 0, 0, 0, 0, 0))

    def _wait_home(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            home = self.latest("HOME_POSITION")
            gpi = self.latest("GLOBAL_POSITION_INT")
            if home is not None and home.latitude != 0 and gpi is not None and gpi.lat != 0:
                return
            self._send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                            mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
            self._wait_message("HOME_POSITION", 0.5)
            if self.proc is None or self.proc.poll() is not None:
                raise SitlError(f"SITL exited before Home was set ({self._log_tail()})")
        raise SitlError(f"SITL gave no valid Home within {timeout_s:g} s wall at speedup {self.speedup:g}")

    def _log_tail(self) -> str:
        path = self.workdir / "sitl.log" if self.workdir else None
        if path is None or not path.exists():
            return "no log"
        return " | ".join(path.read_text(errors="replace").splitlines()[-5:])

    # ------------------------------------------------------------------ what tests read
    def truth(self) -> Truth | None:
        """The aircraft's latest position and attitude from SITL itself."""
        gpi, att = self.latest("GLOBAL_POSITION_INT"), self.latest("ATTITUDE")
        if gpi is None or gpi.lat == 0:
            return None
        yaw = math.degrees(att.yaw) % 360.0 if att is not None else math.nan
        return Truth(time_boot_s=gpi.time_boot_ms / 1000.0, lat_deg=gpi.lat / 1e7, lon_deg=gpi.lon / 1e7,
                     alt_rel_m=gpi.relative_alt / 1000.0, heading_deg=gpi.hdg / 100.0 if gpi.hdg != 65535 else yaw,
                     yaw_deg=yaw, groundspeed_m_s=math.hypot(gpi.vx, gpi.vy) / 100.0)

    def sim_time_s(self) -> float | None:
        """SITL's own clock (time since boot, simulated seconds)."""
        gpi = self.latest("GLOBAL_POSITION_INT")
        return gpi.time_boot_ms / 1000.0 if gpi is not None else None

    def _ask(self, kind: str, msg: Any, accept: Callable[[Any], bool], timeout_s: float) -> Any:
        """Send ``msg`` until a ``kind`` message that ``accept`` takes arrives (None after timeout_s)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                self._latest.pop(kind, None)
            self._send(msg)
            end = min(deadline, time.monotonic() + 0.5)
            while time.monotonic() < end:
                got = self._wait_message(kind, end - time.monotonic())
                if got is not None and accept(got):
                    return got
                with self._lock:
                    self._latest.pop(kind, None)
        return None

    def mission_items(self, timeout_s: float = 10.0) -> list[Any] | None:
        """The mission on board (MISSION_ITEM_INT, seq 0 = Home), downloaded on the monitor link; None
        when it could not be read (ArduPlane refuses a download while an upload is under way)."""
        deadline = time.monotonic() + timeout_s
        count = self._ask("MISSION_COUNT", mavlink.MAVLink_mission_request_list_message(1, 1, 0),
                          lambda m: m.mission_type == 0, timeout_s)
        if count is None:
            return None
        items = []
        for seq in range(count.count):
            item = self._ask("MISSION_ITEM_INT", mavlink.MAVLink_mission_request_int_message(1, 1, seq, 0),
                             lambda m, seq=seq: m.seq == seq, max(0.1, deadline - time.monotonic()))
            if item is None:
                return None
            items.append(item)
        self._send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_ACCEPTED, 0))
        return items

    def get_param(self, name: str, timeout_s: float = PARAM_TIMEOUT_S) -> float | None:
        """One parameter's value as SITL reports it (PARAM_REQUEST_READ on the monitor link)."""
        msg = self._ask("PARAM_VALUE", mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1),
                        lambda m: m.param_id == name, timeout_s)
        return float(msg.param_value) if msg is not None else None
