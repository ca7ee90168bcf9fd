"""``Vehicle``: the one async facade through which pathguard talks to an ArduPlane autopilot.

MAVSDK 4 does missions (mission_raw), telemetry and acknowledged commands (mavlink_direct); the
port itself belongs to pathguard (MAVSDK on ``raw://``, see ``wire.py``) so that RC overrides can go
out as the GCS system id on the same link while everything else carries the companion's ids.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import threading
import time
from collections import Counter
from collections.abc import AsyncIterator, Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

from mavsdk.component_type import ComponentType
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkDirectResult, MavlinkMessage
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw, MissionRawError, MissionRawResult
from mavsdk.plugins.telemetry import Telemetry
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.aircraft import Aircraft
from pathguard.configuration import AutopilotConfig, MissionConfig
from pathguard.geodesy import LocalFrame
from pathguard.link import sdk as sdkutil
from pathguard.link.errors import CommandError, LinkError, MissionError, ModeChangeError, NotArduPlaneError
from pathguard.link.missions import Mismatch, compare_missions, copy_items
from pathguard.link.state import Home, Identity, PlaneMode, VehicleState, mode_name
from pathguard.link.surfaces import RcMap, SurfaceCommand, command_pwm, override_channels, release_channels
from pathguard.link.transport import parse_url
from pathguard.link.wire import Wire
from pathguard.logs import get_logger

log = get_logger("pathguard.link")

MONITOR_PERIOD_S = 0.1  # state snapshots go out at least this often
MODE_CONFIRM_TIMEOUT_S = 3.0
ARM_RETRY_S = 2.0  # between arming attempts while pre-arm checks refuse
_ARM_REFUSALS = {"MAV_RESULT_FAILED", "MAV_RESULT_TEMPORARILY_REJECTED", "MAV_RESULT_DENIED"}
COMMAND_TIMEOUT_S = 3.0
OVERRIDE_RATE_HZ = 20.0
OVERRIDE_MAX_S = 5.0  # an accepted override also refreshes ArduPilot's GCS-seen clock: keep it short
RELEASE_REPEATS = 3  # release frames are not acknowledged: send a few
MAVSDK_DESTROY_TIMEOUT_S = 5.0
READ_BACK_TRIES = 2  # the pipelined read-back asks again once for what did not come, then MAVSDK reads it
READ_BACK_BATCH = 16  # requests sent at once: a few hundred bytes, within a telemetry radio's buffers
_REJECTIONS = {MissionRawResult.UNSUPPORTED, MissionRawResult.TOO_MANY_MISSION_ITEMS,
               MissionRawResult.INVALID_ARGUMENT, MissionRawResult.INVALID_SEQUENCE,
               MissionRawResult.DENIED, MissionRawResult.CURRENT_INVALID, MissionRawResult.PROTOCOL_ERROR,
               MissionRawResult.MISSION_TYPE_NOT_CONSISTENT}
_AUTOPILOTS = {mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot", mavlink.MAV_AUTOPILOT_PX4: "px4",
               mavlink.MAV_AUTOPILOT_GENERIC: "generic"}
_FIXED_WING_TYPES = {mavlink.MAV_TYPE_FIXED_WING}
_VEHICLES = {mavlink.MAV_TYPE_FIXED_WING: "fixed_wing", mavlink.MAV_TYPE_QUADROTOR: "quadrotor",
             mavlink.MAV_TYPE_HEXAROTOR: "hexarotor", mavlink.MAV_TYPE_GROUND_ROVER: "rover",
             mavlink.MAV_TYPE_SURFACE_BOAT: "boat", mavlink.MAV_TYPE_SUBMARINE: "submarine",
             mavlink.MAV_TYPE_HELICOPTER: "helicopter", mavlink.MAV_TYPE_VTOL_TILTROTOR: "vtol"}
DISTANCE_ORIENTATIONS = frozenset({*range(8), 24, 25})  # 0..7 = 45 deg steps, 24 up, 25 down


@dataclass(frozen=True)
class UploadResult:
    """What became of one ``upload_mission`` call."""

    verified: bool
    outcome: str  # verified | superseded | rejected | mismatch | timeout | failed | no_link | closed
    items: int
    attempts: int
    upload_ms: float
    verify_ms: float
    rejected_seq: int | None = None
    rejected_reason: str | None = None
    mismatches: tuple[Mismatch, ...] = ()
    error: str = ""
    restored_last_verified: bool = False

    def summary(self) -> dict:
        return {"verified": self.verified, "outcome": self.outcome, "items": self.items,
                "attempts": self.attempts, "upload_ms": round(self.upload_ms, 2),
                "verify_ms": round(self.verify_ms, 2), "rejected_seq": self.rejected_seq,
                "rejected_reason": self.rejected_reason, "mismatches": [str(m) for m in self.mismatches],
                "error": self.error, "restored_last_verified": self.restored_last_verified}


class OverrideHandle:
    """An active surface override; ``update`` changes the deflections while it runs."""

    def __init__(self, cmd: SurfaceCommand, rcmap: RcMap, deadline: float) -> None:
        self.deadline = deadline
        self.rcmap = rcmap
        self.frames_sent = 0
        self.released = False
        self.channels: set[int] = set()
        self.update(cmd)

    def update(self, cmd: SurfaceCommand) -> None:
        self.cmd = cmd
        self.pwm = command_pwm(cmd, self.rcmap)
        self.channels |= set(self.pwm)


class Vehicle:
    """Async facade over one autopilot link: ``async with Vehicle(cfg.autopilot, cfg.mission) as v:``.

    One instance is one link for the daemon's lifetime: link losses and autopilot reboots are
    recovered inside (streams asked for again, the mission on board re-verified and a change
    reported in ``recoveries``, for the mission's owner to mend), never by a new instance.
    State: ``state`` / ``state_changed()`` / ``states()`` / ``wait_ready()`` / ``wait_for()``.
    Missions: ``upload_mission`` (verified, superseding), ``verify_mission``, ``download_mission``,
    ``set_current_item``, ``start_mission``, ``resume_auto``. Reroutes: ``reposition``,
    ``change_altitude``, ``set_mode``, ``arm``. Actuation: ``surface_override``. Companion
    messages: ``statustext``, ``send_distance_sensor``.
    """

    def __init__(self, autopilot_cfg: AutopilotConfig | None = None, mission_cfg: MissionConfig | None = None,
                 *, url: str | None = None) -> None:
        self.cfg = autopilot_cfg or AutopilotConfig()
        self.mission_cfg = mission_cfg or MissionConfig()
        self.url = url or self.cfg.url
        self.endpoint = parse_url(self.url)
        self.identity: Identity | None = None
        self.rcmap = RcMap()
        self.aircraft = Aircraft()  # read from the autopilot by read_aircraft()
        self.last_verified_mission: tuple[MissionItem, ...] | None = None
        self._reading_back: _ReadBack | None = None  # the batched read-back under way
        self.mission_on_vehicle_verified = False
        self.commanded_mode: int | None = None  # the last mode set_mode() asked for
        self.statustexts: list[tuple[int, str]] = []
        self._statustext_count = 0
        self.rtt_s = 0.05
        self._state = VehicleState()
        self._changed = asyncio.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._executor = ThreadPoolExecutor(max_workers=3, thread_name_prefix="pathguard-mavsdk")
        self._sdk: Mavsdk | None = None
        self._system: Any = None
        self._raw_sub: Any = None
        self._mission: MissionRaw | None = None
        self._telemetry: Telemetry | None = None
        self._direct: MavlinkDirect | None = None
        self._latest: sdkutil.Latest | None = None
        self._wire: Wire | None = None
        self._tasks: set[asyncio.Task] = set()
        self._transfers: set[asyncio.Future] = set()
        self._overrides: set[OverrideHandle] = set()
        self._upload_lock = asyncio.Lock()
        self._upload_gen = 0
        self._link_ok = False
        self._hb: Any = None
        self._mission_current: int | None = None
        self._last_reached: int | None = None
        self._reached_count = 0  # MISSION_ITEM_REACHED messages: the same seq twice is two events
        self._last_request_seq: int | None = None
        self._mission_nack: int | None = None
        self._mission_nacked = asyncio.Event()  # set with _mission_nack: a rejection waits on it
        self._frame: LocalFrame | None = None
        self._t0 = time.monotonic()
        self._closed = False
        self._params: dict[str, float] = {}
        self._param_waiters: dict[str, asyncio.Future] = {}
        self._autopilot_version: Any = None
        self.reboots = 0  # autopilot restarts seen (boot status again, or time_boot_ms going back)
        self.recoveries: list[dict[str, Any]] = []  # each re-verification after a link loss or reboot
        self.invalid: Counter[str] = Counter()  # telemetry values refused (NaN, lat > 90, ...), by slot
        self._time_boot_ms: int | None = None
        # (monotonic s when heard, autopilot boot s): the autopilot's own clock, which a simulator runs fast
        self.autopilot_clock: tuple[float, float] | None = None

    # ------------------------------------------------------------------ lifecycle
    async def __aenter__(self) -> Vehicle:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def connect(self) -> Identity:
        """Open the link, wait for the autopilot's HEARTBEAT, identify it, subscribe and request streams."""
        if self._sdk is not None:
            raise LinkError("connect(): already connected")
        self._loop = asyncio.get_running_loop()
        self._changed = asyncio.Event()
        sdkutil.route_mavsdk_logs()
        cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        cfg.system_id = self.cfg.system_id
        cfg.component_id = self.cfg.component_id
        self._sdk = Mavsdk(cfg)
        self._wire = Wire(self.endpoint, system_id=self.cfg.system_id, component_id=self.cfg.component_id,
                          gcs_system_id=self.cfg.gcs_system_id)
        try:
            self._raw_sub = self._sdk.subscribe_raw_bytes_to_be_sent(self._wire.from_mavsdk)
            await self._run_blocking(self._sdk.add_any_connection_with_handle, "raw://")
            self._install_wire_handlers()
            try:
                self._wire.start(self._loop, self._sdk)
            except OSError as exc:
                raise LinkError(f"connect(): cannot open {self.url}: {exc}") from exc
            hb = await self._wait_first_heartbeat(self.cfg.connect_timeout_s)
            self._wire.autopilot_system_id = hb.get_srcSystem()
            self._system = await self._first_autopilot(self.cfg.connect_timeout_s)
            self._setup_plugins()
            self.identity = await self._identify(hb)
            log.info("autopilot_found", url=self.url, system_id=self.identity.system_id,
                     autopilot=self.identity.autopilot, vehicle=self.identity.vehicle,
                     firmware=self.identity.firmware)
            if self.cfg.require_arduplane and not self.identity.is_arduplane:
                raise NotArduPlaneError(
                    f"connect(): {self.url} answers as {self.identity.autopilot} {self.identity.vehicle} "
                    f"(MAV_AUTOPILOT {self.identity.mav_autopilot}, MAV_TYPE {self.identity.mav_type}), "
                    "not a fixed-wing ArduPilot; set autopilot.require_arduplane = false to allow it")
            self._apply_timeouts(0)
            self._link_ok = True
            self._spawn(self._monitor(), "monitor")
            await self._request_streams()
            self._spawn(self._check_streams(), "stream_check")
            await self._read_link_params()
            self._publish()
            return self.identity
        except BaseException:
            await self.close()
            raise

    async def close(self) -> None:
        """Release overrides, cancel transfers, stop tasks, drop subscriptions, then destroy MAVSDK."""
        if self._closed:
            return
        self._closed = True
        for handle in list(self._overrides):
            self._send_release(handle)
        await self._cancel_transfers()
        for task in list(self._tasks):
            task.cancel()
        if self._tasks:
            await asyncio.gather(*self._tasks, return_exceptions=True)
        for plugin in (self._telemetry, self._mission, self._direct):
            if plugin is not None:
                plugin.destroy()
        self._telemetry = self._mission = self._direct = None
        if self._sdk is not None and self._raw_sub is not None:
            self._sdk.unsubscribe_raw_bytes_to_be_sent(self._raw_sub)
        if self._wire is not None:
            self._wire.close()
        if self._sdk is not None:
            await self._destroy_sdk(self._sdk)
        self._sdk = None
        self._executor.shutdown(wait=False, cancel_futures=True)
        self._link_ok = False
        log.info("link_closed", url=self.url)

    async def _destroy_sdk(self, sdk: Mavsdk) -> None:
        # destroy() can hang inside MAVSDK; a daemon thread keeps that from hanging the process too.
        done = asyncio.get_running_loop().create_future()
        loop = asyncio.get_running_loop()

        def run() -> None:
            sdk.destroy()
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(lambda: done.done() or done.set_result(None))

        threading.Thread(target=run, name="pathguard-mavsdk-destroy", daemon=True).start()
        try:
            await asyncio.wait_for(asyncio.shield(done), MAVSDK_DESTROY_TIMEOUT_S)
        except TimeoutError:
            log.error("mavsdk_destroy_hung", timeout_s=MAVSDK_DESTROY_TIMEOUT_S)

    def _spawn(self, coro: Any, name: str) -> asyncio.Task:
        task = asyncio.create_task(coro, name=f"pathguard-link-{name}")
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task) -> None:
        self._tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            log.error("link_task_failed", task=task.get_name(), error=repr(task.exception()))

    async def _run_blocking(self, fn: Callable[..., Any], *args: Any) -> Any:
        return await asyncio.get_running_loop().run_in_executor(self._executor, fn, *args)

    def add_byte_tap(self, tap: Callable[[bytes, bool], None]) -> None:
        """Every MAVLink frame in (``incoming`` True) and out, one per call, e.g. for a tlog; called on link threads."""
        if self._wire is None:
            raise LinkError("add_byte_tap(): connect first")
        self._wire.taps.append(tap)

    def sent_monotonic(self, msg_name: str) -> float | None:
        """When the last ``msg_name`` packet went out on the transport (monotonic s), if ever."""
        if self._wire is None:
            return None
        return self._wire.sent_monotonic.get(getattr(mavlink, f"MAVLINK_MSG_ID_{msg_name}"))

    # ------------------------------------------------------------------ discovery
    async def _wait_first_heartbeat(self, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._hb is not None:
                return self._hb
            await asyncio.sleep(0.02)
        raise LinkError(f"connect(): no autopilot HEARTBEAT on {self.url} within {timeout_s:g} s")

    async def _first_autopilot(self, timeout_s: float) -> Any:
        assert self._sdk is not None and self._loop is not None
        handle: list[Any] = []
        fut = sdkutil.call_async(self._loop, lambda cb: handle.append(self._sdk.first_autopilot_async(timeout_s, cb)))
        try:
            (system,) = await fut
        finally:
            if handle:
                self._sdk.cancel_first_autopilot(handle[0])
        if system is None:
            raise LinkError(f"connect(): MAVSDK saw no autopilot on {self.url} within {timeout_s:g} s")
        return system

    async def _identify(self, hb: Any) -> Identity:
        firmware = "unknown"
        with contextlib.suppress(CommandError, TimeoutError):
            await self._command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                     timeout_s=1.5)
            for _ in range(10):
                if self._autopilot_version is not None:
                    break
                await asyncio.sleep(0.05)
        if self._autopilot_version is not None:
            v = self._autopilot_version.flight_sw_version
            firmware = f"{(v >> 24) & 0xFF}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}"
        return Identity(system_id=hb.get_srcSystem(), component_id=hb.get_srcComponent(),
                        autopilot=_AUTOPILOTS.get(hb.autopilot, f"mav_autopilot_{hb.autopilot}"),
                        mav_autopilot=hb.autopilot,
                        vehicle="fixed_wing" if hb.type in _FIXED_WING_TYPES else _VEHICLES.get(
                            hb.type, f"mav_type_{hb.type}"),
                        mav_type=hb.type, firmware=firmware)

    def _setup_plugins(self) -> None:
        assert self._loop is not None
        self._mission = MissionRaw(self._system)
        self._direct = MavlinkDirect(self._system)
        self._telemetry = Telemetry(self._system)
        self._latest = sdkutil.Latest(self._loop, self._publish)
        t = self._telemetry
        t.subscribe_position(self._checked("position", _valid_position))
        t.subscribe_home(self._checked("home", _valid_position))
        t.subscribe_attitude_euler(self._checked("attitude", _valid_attitude))
        t.subscribe_velocity_ned(self._checked("velocity", _valid_velocity))
        t.subscribe_fixedwing_metrics(self._checked("fw", _valid_fw))

    def _checked(self, key: str, valid: Callable[[Any], bool]) -> Callable[..., None]:
        """A telemetry slot that refuses impossible values: the state keeps the last good one."""
        assert self._latest is not None
        store = self._latest.setter(key)

        def check(value: Any, user_data: Any = None) -> None:
            try:
                ok = valid(value)
            except (AttributeError, TypeError, ValueError):
                ok = False
            if ok:
                store(value, user_data)
            else:
                self.invalid[key] += 1

        return check

    # ------------------------------------------------------------------ wire (pymavlink) handlers
    def _install_wire_handlers(self) -> None:
        assert self._wire is not None
        w = self._wire
        w.on("HEARTBEAT", self._on_heartbeat)
        w.on("MISSION_CURRENT", self._on_mission_current)
        w.on("MISSION_ITEM_REACHED", self._on_item_reached)
        w.on("MISSION_REQUEST", self._on_mission_request)
        w.on("MISSION_REQUEST_INT", self._on_mission_request)
        w.on("MISSION_ACK", self._on_mission_ack)
        w.on("MISSION_ITEM_INT", self._on_read_back)
        w.on("MISSION_COUNT", self._on_read_back)
        w.on("STATUSTEXT", self._on_statustext)
        w.on("AUTOPILOT_VERSION", self._on_autopilot_version)
        w.on("PARAM_VALUE", self._on_param_value)
        w.on("GLOBAL_POSITION_INT", self._on_global_position)

    def _from_autopilot(self, msg: Any) -> bool:
        sysid = self._wire.autopilot_system_id if self._wire else None
        return sysid is None or msg.get_srcSystem() == sysid

    def _on_heartbeat(self, msg: Any) -> None:
        assert self._wire is not None
        if not self._wire.is_autopilot_heartbeat(msg):
            return
        if self._hb is None or self._from_autopilot(msg):
            prev = self._hb
            self._hb = msg
            if (prev is not None and prev.system_status in _RUNNING_STATES
                    and msg.system_status in _BOOTING_STATES):
                self._note_reboot("system_status")
            if prev is not None and prev.custom_mode != msg.custom_mode:
                log.info("mode_changed", mode=mode_name(msg.custom_mode), previous=mode_name(prev.custom_mode))
            self._publish()

    def _on_global_position(self, msg: Any) -> None:
        if not self._from_autopilot(msg):
            return
        last, self._time_boot_ms = self._time_boot_ms, msg.time_boot_ms
        self.autopilot_clock = (time.monotonic(), msg.time_boot_ms / 1000.0)
        if last is not None and msg.time_boot_ms + 2000 < last:
            self._note_reboot("time_boot_ms")

    def _note_reboot(self, cue: str) -> None:
        """The autopilot restarted: its mission and stream rates may be gone; recover as after a link loss."""
        self.reboots += 1
        self.mission_on_vehicle_verified = False
        self._time_boot_ms = None
        log.warning("autopilot_rebooted", cue=cue, reboots=self.reboots)
        if not self._closed:
            self._spawn(self._on_reconnect("reboot"), "reboot")

    def _on_mission_current(self, msg: Any) -> None:
        if self._from_autopilot(msg) and msg.seq != self._mission_current:
            self._mission_current = msg.seq
            self._publish()

    def _on_item_reached(self, msg: Any) -> None:
        if self._from_autopilot(msg):
            self._last_reached = msg.seq
            self._reached_count += 1
            log.info("mission_item_reached", seq=msg.seq)
            self._publish()

    def _on_mission_request(self, msg: Any) -> None:
        if self._from_autopilot(msg) and msg.target_system == self.cfg.system_id:
            self._last_request_seq = msg.seq

    def _on_mission_ack(self, msg: Any) -> None:
        if (self._from_autopilot(msg) and msg.target_system == self.cfg.system_id
                and msg.type != mavlink.MAV_MISSION_ACCEPTED):
            self._mission_nack = msg.type
            self._mission_nacked.set()

    def _on_read_back(self, msg: Any) -> None:
        rb = self._reading_back
        if rb is not None and self._from_autopilot(msg) and msg.target_system == self.cfg.system_id \
                and getattr(msg, "mission_type", 0) == 0:
            rb.got["count" if msg.get_type() == "MISSION_COUNT" else msg.seq] = msg
            if not rb.missing():
                rb.done.set()

    def _on_statustext(self, msg: Any) -> None:
        if self._from_autopilot(msg):
            self.statustexts.append((msg.severity, msg.text))
            self._statustext_count += 1
            del self.statustexts[:-100]
            log.info("autopilot_statustext", severity=msg.severity, text=msg.text)

    def _on_autopilot_version(self, msg: Any) -> None:
        if self._from_autopilot(msg):
            self._autopilot_version = msg

    def _on_param_value(self, msg: Any) -> None:
        if not self._from_autopilot(msg):
            return
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else str(msg.param_id)
        self._params[name] = msg.param_value
        fut = self._param_waiters.pop(name, None)
        if fut is not None and not fut.done():
            fut.set_result(msg.param_value)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> VehicleState:
        """The latest snapshot (immutable)."""
        return self._state

    @property
    def link_ok(self) -> bool:
        return self._link_ok

    def _publish(self) -> None:
        now = time.monotonic()
        lat = self._latest
        pos = lat.get("position") if lat else None
        home_raw = lat.get("home") if lat else None
        att = lat.get("attitude") if lat else None
        vel = lat.get("velocity") if lat else None
        fw = lat.get("fw") if lat else None
        hb = self._hb
        home = None
        if home_raw is not None and math.isfinite(home_raw.latitude_deg) and not (
                home_raw.latitude_deg == 0.0 and home_raw.longitude_deg == 0.0):
            home = Home(home_raw.latitude_deg, home_raw.longitude_deg, home_raw.absolute_altitude_m)
            if self._frame is None or (self._frame.lat_deg, self._frame.lon_deg, self._frame.alt_m) != (
                    home.lat_deg, home.lon_deg, home.alt_m):
                self._frame = LocalFrame(home.lat_deg, home.lon_deg, home.alt_m)
        values: dict[str, Any] = {}
        if pos is not None:
            values.update(lat_deg=pos.latitude_deg, lon_deg=pos.longitude_deg,
                          alt_amsl_m=pos.absolute_altitude_m, alt_rel_m=pos.relative_altitude_m)
            if self._frame is not None and math.isfinite(pos.latitude_deg) and pos.latitude_deg != 0.0:
                e, n, u = self._frame.to_enu(pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m)
                values.update(e_m=float(e), n_m=float(n), u_m=float(u))
        if att is not None:
            values.update(roll_deg=att.roll_deg, pitch_deg=att.pitch_deg, yaw_deg=att.yaw_deg)
        if vel is not None:
            values["groundspeed_m_s"] = math.hypot(vel.north_m_s, vel.east_m_s)
            values["course_deg"] = math.degrees(math.atan2(vel.east_m_s, vel.north_m_s)) % 360.0
        # Heading from ATTITUDE's yaw (float radians); VFR_HUD's is whole degrees, 0.5 deg is ~2 m at 200 m.
        if att is not None and math.isfinite(att.yaw_deg):
            values["heading_deg"] = att.yaw_deg % 360.0
        if fw is not None:
            values["airspeed_m_s"] = fw.airspeed_m_s
            if math.isfinite(fw.throttle_percentage) and 0.0 <= fw.throttle_percentage <= 100.0:
                values["throttle_pct"] = fw.throttle_percentage
            if "heading_deg" not in values and math.isfinite(fw.heading_deg):
                values["heading_deg"] = fw.heading_deg
        link_age = self._wire.heartbeat_age_s() if self._wire else math.inf
        state = replace(self._state, t_monotonic=now, home=home or self._state.home,
                        custom_mode=hb.custom_mode if hb is not None else None,
                        armed=bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) if hb is not None else False,
                        mission_current=self._mission_current, last_item_reached=self._last_reached,
                        items_reached=self._reached_count,
                        link_ok=self._link_ok, link_age_s=link_age, **values)
        if pos is not None and lat is not None and "position" in lat.stamps:
            state = replace(state, position_age_s=now - lat.stamps["position"])
        self._state = state
        changed, self._changed = self._changed, asyncio.Event()
        changed.set()

    async def state_changed(self, timeout_s: float | None = None) -> VehicleState:
        """Wait for the next snapshot."""
        event = self._changed
        if timeout_s is None:
            await event.wait()
        else:
            await asyncio.wait_for(event.wait(), timeout_s)
        return self._state

    async def states(self) -> AsyncIterator[VehicleState]:
        """Every new snapshot (a slow consumer skips to the newest, never a backlog)."""
        while not self._closed:
            yield await self.state_changed()

    async def wait_for(self, predicate: Callable[[VehicleState], bool], timeout_s: float,
                       what: str = "condition") -> VehicleState:
        """The first snapshot satisfying ``predicate``; TimeoutError naming ``what`` otherwise."""
        try:
            async with asyncio.timeout(timeout_s):
                while not predicate(self._state):
                    await self.state_changed()
        except TimeoutError:
            raise TimeoutError(f"{what} not seen within {timeout_s:g} s") from None
        return self._state

    async def wait_ready(self, timeout_s: float | None = None) -> VehicleState:
        """Wait for a valid global position and Home (ArduPlane: ~20 s after boot)."""
        timeout = self.cfg.ready_timeout_s if timeout_s is None else timeout_s
        return await self.wait_for(lambda s: s.ready, timeout, "valid position and home")

    @property
    def frame(self) -> LocalFrame | None:
        """The local ENU frame around the autopilot's Home, once known."""
        return self._frame

    # ------------------------------------------------------------------ monitor / link loss
    async def _monitor(self) -> None:
        assert self._wire is not None
        home_ask = 0.0
        while True:
            await asyncio.sleep(MONITOR_PERIOD_S)
            age = self._wire.heartbeat_age_s()
            if self._link_ok and age > self.cfg.heartbeat_timeout_s:
                self._link_ok = False
                log.warning("link_lost", url=self.url, heartbeat_age_s=round(age, 2))
            elif not self._link_ok and age < self.cfg.heartbeat_timeout_s and not self._closed:
                self._link_ok = True
                log.info("link_restored", url=self.url)
                self._spawn(self._on_reconnect("link"), "reconnect")
            now = time.monotonic()
            if self._link_ok and self._state.home is None and now - home_ask > 2.0:
                home_ask = now
                self._send_request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
            self._publish()

    async def _on_reconnect(self, cause: str = "link") -> None:
        await self._request_streams()
        self._spawn(self._check_streams(), "stream_check")
        if self.last_verified_mission is None:
            return
        gen = self._upload_gen
        async with self._upload_lock:
            try:
                try:
                    got = await self._download()
                except LinkError:  # the first transfer after a silence often meets a stale one: once more
                    await asyncio.sleep(0.5)
                    got = await self._download()
            except LinkError as exc:
                log.warning("mission_reverify_failed", error=str(exc))
                self.mission_on_vehicle_verified = False
                self.recoveries.append({"cause": cause, "outcome": "download_failed"})
                return
            want = self.last_verified_mission
            diffs = compare_missions(want, got)
            self.mission_on_vehicle_verified = not diffs
        if not diffs:
            log.info("mission_reverified", items=len(got))
            self.recoveries.append({"cause": cause, "outcome": "verified", "items": len(got)})
        elif gen != self._upload_gen:
            # A newer upload started meanwhile: it, not the mission from before, is what must fly.
            self.recoveries.append({"cause": cause, "outcome": "superseded", "items": len(got)})
        else:
            # Reported, not mended: the mission owner decides what goes on board (the plan in force).
            log.warning("mission_changed_while_away", mismatches=[str(d) for d in diffs[:5]])
            self.recoveries.append({"cause": cause, "outcome": "changed", "items": len(want), "found": len(got)})

    # ------------------------------------------------------------------ streams and params
    async def _request_streams(self) -> None:
        rate = self.cfg.stream_rate_hz
        wanted = ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, rate), (mavlink.MAVLINK_MSG_ID_ATTITUDE, rate),
                  (mavlink.MAVLINK_MSG_ID_VFR_HUD, rate), (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 2.0),
                  (mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0.5))
        refused = []
        for msg_id, hz in wanted:
            t0 = time.monotonic()
            try:
                await self._command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz, timeout_s=1.5)
                self.rtt_s = 0.8 * self.rtt_s + 0.2 * (time.monotonic() - t0)
            except (CommandError, TimeoutError) as exc:
                refused.append((msg_id, str(exc)))
        if refused:
            self._request_data_streams(rate)
        log.info("streams_requested", rate_hz=rate, refused=[m for m, _ in refused],
                 fallback="REQUEST_DATA_STREAM" if refused else None)

    def _request_data_streams(self, rate_hz: float) -> None:
        assert self._wire is not None
        sysid = self._wire.autopilot_system_id or 1
        for stream in (mavlink.MAV_DATA_STREAM_POSITION, mavlink.MAV_DATA_STREAM_EXTRA1,
                       mavlink.MAV_DATA_STREAM_EXTRA2, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS):
            self._wire.send(mavlink.MAVLink_request_data_stream_message(sysid, 1, stream, int(rate_hz), 1))

    async def _check_streams(self) -> None:
        """The rates asked for must arrive; if not, ask again the old way (REQUEST_DATA_STREAM)."""
        assert self._wire is not None
        before = self._wire.counts["GLOBAL_POSITION_INT"]
        window_s = 2.0
        await asyncio.sleep(window_s)
        got_hz = (self._wire.counts["GLOBAL_POSITION_INT"] - before) / window_s
        if got_hz < 0.5 * self.cfg.stream_rate_hz and self._link_ok:
            log.warning("stream_rate_low", message="GLOBAL_POSITION_INT", rate_hz=got_hz,
                        wanted_hz=self.cfg.stream_rate_hz)
            self._request_data_streams(self.cfg.stream_rate_hz)
        else:
            log.info("stream_rate_ok", message="GLOBAL_POSITION_INT", rate_hz=got_hz)

    def _send_request_message(self, msg_id: int) -> None:
        if self._wire is None:
            return
        sysid = self._wire.autopilot_system_id or 1
        self._wire.send(mavlink.MAVLink_command_long_message(
            sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0))

    async def read_param(self, name: str, timeout_s: float = 1.0) -> float | None:
        """One parameter's value (PARAM_REQUEST_READ), or None if the autopilot does not answer."""
        assert self._wire is not None and self._loop is not None
        fut = self._loop.create_future()
        self._param_waiters[name] = fut
        sysid = self._wire.autopilot_system_id or 1
        for _ in range(2):
            self._wire.send(mavlink.MAVLink_param_request_read_message(sysid, 1, name.encode(), -1))
            try:
                return await asyncio.wait_for(asyncio.shield(fut), timeout_s / 2)
            except TimeoutError:
                continue
        self._param_waiters.pop(name, None)
        return None

    async def set_param(self, name: str, value: float, timeout_s: float = 1.5) -> float | None:
        """PARAM_SET, then the value the autopilot reports back (None: it did not answer, e.g. no such name).

        ArduPilot answers a PARAM_SET with PARAM_VALUE; a name it does not know gets no answer. The value
        read back may differ from the one asked for (rounded to the parameter's type, or clamped).
        """
        assert self._wire is not None and self._loop is not None
        sysid = self._wire.autopilot_system_id or 1
        for _ in range(2):
            fut = self._loop.create_future()
            self._param_waiters[name] = fut
            self._wire.send(mavlink.MAVLink_param_set_message(sysid, 1, name.encode(), float(value),
                                                              mavlink.MAV_PARAM_TYPE_REAL32))
            try:
                got = await asyncio.wait_for(asyncio.shield(fut), timeout_s / 2)
            except TimeoutError:
                continue
            if abs(got - value) <= 1e-3 * max(1.0, abs(value)):
                return got
            # An echo of the old value can cross our request on the wire: read once more to be sure.
            again = await self.read_param(name, timeout_s / 2)
            return again if again is not None else got
        self._param_waiters.pop(name, None)
        return None

    async def read_aircraft(self) -> Aircraft:
        """Bank limit, airspeeds and L1 tuning from the autopilot (4.5+ names, else the older centi-unit ones);
        what it does not answer keeps the value read before (or the default)."""
        a = self.aircraft
        # Asked all at once: each is answered on its own, and one the firmware lacks costs its timeout once.
        bank, cruise, low, high, period, damping, stall = await asyncio.gather(
            self._param_either("ROLL_LIMIT_DEG", "LIM_ROLL_CD", 0.01),
            self._param_either("AIRSPEED_CRUISE", "TRIM_ARSPD_CM", 0.01),
            self._param_either("AIRSPEED_MIN", "ARSPD_FBW_MIN", 1.0),
            self._param_either("AIRSPEED_MAX", "ARSPD_FBW_MAX", 1.0),
            self.read_param("NAVL1_PERIOD", 0.6), self.read_param("NAVL1_DAMPING", 0.6),
            self.read_param("STALL_PREVENTION", 0.6))
        self.aircraft = Aircraft(bank_limit_deg=bank if bank and 0 < bank < 90 else a.bank_limit_deg,
                                 airspeed_cruise_m_s=cruise if cruise and cruise > 0 else a.airspeed_cruise_m_s,
                                 airspeed_min_m_s=low if low and low > 0 else a.airspeed_min_m_s,
                                 airspeed_max_m_s=high if high and high > 0 else a.airspeed_max_m_s,
                                 navl1_period_s=period if period and period > 0 else a.navl1_period_s,
                                 navl1_damping=damping if damping and damping > 0 else a.navl1_damping,
                                 stall_prevention=bool(stall) if stall is not None else a.stall_prevention)
        log.info("aircraft", **self.aircraft.__dict__)
        return self.aircraft

    async def _param_either(self, name: str, old_name: str, old_scale: float) -> float | None:
        value = await self.read_param(name, 0.6)
        if value is None:
            old = await self.read_param(old_name, 0.6)
            value = old * old_scale if old is not None else None
        return value

    async def _read_link_params(self) -> None:
        """RCMAP_* for the override channels; MAV_GCS_SYSID (4.7) or SYSID_MYGCS to check our GCS id."""
        names = ("RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW")
        values = await asyncio.gather(*(self.read_param(n, 0.6) for n in names))
        if all(v is not None for v in values):
            try:
                self.rcmap = RcMap(*(int(v) for v in values))  # type: ignore[arg-type]
            except ValueError as exc:
                log.warning("rcmap_invalid", error=str(exc))
        gcs = await self._param_either("MAV_GCS_SYSID", "SYSID_MYGCS", 1.0)
        if gcs is not None and int(gcs) != self.cfg.gcs_system_id:
            log.warning("gcs_sysid_mismatch", autopilot=int(gcs), configured=self.cfg.gcs_system_id,
                        effect="RC overrides will be ignored by the autopilot")
        log.info("link_params", rcmap=[self.rcmap.roll, self.rcmap.pitch, self.rcmap.throttle, self.rcmap.yaw],
                 rcmap_from_autopilot=all(v is not None for v in values),
                 gcs_sysid=None if gcs is None else int(gcs))

    # ------------------------------------------------------------------ commands
    async def _command(self, name: str, fields: dict[str, Any], timeout_s: float) -> int:
        if self._direct is None or self._loop is None or self._wire is None:
            raise LinkError(f"{name}: not connected")
        sysid = self._wire.autopilot_system_id or 1
        fields = {"target_system": sysid, "target_component": 1, **fields}
        msg = MavlinkMessage(message_name=name, system_id=self.cfg.system_id, component_id=self.cfg.component_id,
                             target_system_id=sysid, target_component_id=1, fields_json=json.dumps(fields))
        direct = self._direct
        fut = sdkutil.call_async(self._loop, lambda cb: direct.send_command_async(msg, cb), direct)
        origin = f"{name} {fields.get('command')}"
        try:
            result, ack, _ = await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            raise TimeoutError(f"{origin}: no COMMAND_ACK within {timeout_s:g} s") from None
        if result != MavlinkDirectResult.SUCCESS:
            raise CommandError(origin, result.name)
        mav_result = int(json.loads(ack.fields_json or "{}").get("result", -1))
        if mav_result != mavlink.MAV_RESULT_ACCEPTED:
            name_ = mavlink.enums["MAV_RESULT"].get(mav_result)
            raise CommandError(origin, name_.name if name_ else f"result {mav_result}")
        return mav_result

    async def _command_long(self, command: int, *params: float, timeout_s: float = COMMAND_TIMEOUT_S) -> int:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        fields = {"command": command, "confirmation": 0, **{f"param{i + 1}": p[i] for i in range(7)}}
        return await self._command("COMMAND_LONG", fields, timeout_s)

    async def _command_int(self, command: int, frame: int, params: Sequence[float], x: int, y: int, z: float,
                           timeout_s: float = COMMAND_TIMEOUT_S) -> int:
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        fields = {"command": command, "frame": frame, "current": 0, "autocontinue": 0,
                  **{f"param{i + 1}": p[i] for i in range(4)}, "x": int(x), "y": int(y), "z": float(z)}
        return await self._command("COMMAND_INT", fields, timeout_s)

    async def set_mode(self, custom_mode: int, timeout_s: float = MODE_CONFIRM_TIMEOUT_S) -> None:
        """DO_SET_MODE, confirmed only when the autopilot's HEARTBEAT shows the mode."""
        if self._state.custom_mode == custom_mode:
            return
        # Before it is sent: the HEARTBEAT that shows the mode may be read before this call returns,
        # and whoever watches for a pilot's mode change must know this one was pathguard's own.
        self.commanded_mode = custom_mode
        await self._command_long(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                 custom_mode)
        await self._confirm_mode(custom_mode, timeout_s, f"set_mode({mode_name(custom_mode)})")

    async def _confirm_mode(self, custom_mode: int, timeout_s: float, origin: str) -> None:
        if self._state.custom_mode == custom_mode:
            return
        try:
            await self.wait_for(lambda s: s.custom_mode == custom_mode, timeout_s, f"mode {mode_name(custom_mode)}")
        except TimeoutError:
            raise ModeChangeError(f"{origin}: HEARTBEAT still shows {self._state.mode} after {timeout_s:g} s") from None
        log.info("mode_confirmed", mode=mode_name(custom_mode), origin=origin)

    async def arm(self, timeout_s: float = MODE_CONFIRM_TIMEOUT_S, *, prearm_wait_s: float = 0.0) -> None:
        """Arm, confirmed by HEARTBEAT. While the autopilot refuses (ArduPlane's pre-arm checks can
        fail for a while after Home is valid: EKF, gyros, GPS), ask again every ARM_RETRY_S for up to
        ``prearm_wait_s``; the error names the autopilot's last PreArm reason."""
        if self._state.armed:
            return
        deadline = time.monotonic() + prearm_wait_s
        n_since = self._statustext_count
        while True:
            try:
                await self._command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                break
            except CommandError as exc:
                reason = await self._prearm_reason(n_since)
                if exc.result not in _ARM_REFUSALS or time.monotonic() + ARM_RETRY_S > deadline:
                    raise CommandError("arm()", f"{exc.result}: {reason or 'no PreArm reason given'}") from None
                log.warning("arm_refused", result=exc.result, reason=reason, retry_s=ARM_RETRY_S)
                await asyncio.sleep(ARM_RETRY_S)
        try:
            await self.wait_for(lambda s: s.armed, timeout_s, "armed")
        except TimeoutError:
            raise CommandError("arm()", f"HEARTBEAT not armed after {timeout_s:g} s") from None
        log.info("armed")

    async def reposition(self, lat_deg: float, lon_deg: float, alt_rel_m: float, *,
                         loiter_radius_m: float | None = None, ccw: bool = False) -> float:
        """GUIDED flight to a point (MAV_CMD_DO_REPOSITION, switching mode); returns the ack round trip (s)."""
        lat_deg, lon_deg, alt_rel_m = float(lat_deg), float(lon_deg), float(alt_rel_m)
        if not (-90 <= lat_deg <= 90 and -180 <= lon_deg <= 180) or not math.isfinite(alt_rel_m):
            raise ValueError(f"reposition(): not a valid target ({lat_deg}, {lon_deg}, {alt_rel_m})")
        t0 = time.monotonic()
        radius = abs(loiter_radius_m) if loiter_radius_m else 0.0
        await self._command_int(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                (-1.0, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, radius, 1.0 if ccw else 0.0),
                                round(lat_deg * 1e7), round(lon_deg * 1e7), alt_rel_m)
        rtt = time.monotonic() - t0
        await self._confirm_mode(PlaneMode.GUIDED, MODE_CONFIRM_TIMEOUT_S, "reposition()")
        log.info("reposition", lat_deg=lat_deg, lon_deg=lon_deg, alt_rel_m=alt_rel_m, radius_m=radius,
                 ack_ms=round(rtt * 1000, 1))
        return rtt

    async def change_speed(self, airspeed_m_s: float | None) -> None:
        """MAV_CMD_DO_CHANGE_SPEED (airspeed): in AUTO and GUIDED only, inside [AIRSPEED_MIN, AIRSPEED_MAX];
        ``None`` returns to AIRSPEED_CRUISE (-2). ArduPlane drops it on every mode change: send it again."""
        speed = -2.0 if airspeed_m_s is None else float(airspeed_m_s)
        await self._command_long(mavlink.MAV_CMD_DO_CHANGE_SPEED, 0.0, speed, -1.0)
        log.info("change_speed", airspeed_m_s=airspeed_m_s)

    async def change_altitude(self, alt_rel_m: float) -> None:
        """In GUIDED: MAV_CMD_GUIDED_CHANGE_ALTITUDE; otherwise a GUIDED reposition here at that altitude."""
        if self._state.custom_mode == PlaneMode.GUIDED:
            await self._command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                    (0.0, 0.0, 0.0, 0.0), 0, 0, alt_rel_m)
            log.info("change_altitude", alt_rel_m=alt_rel_m)
            return
        s = self._state
        if not s.position_valid:
            raise LinkError("change_altitude(): no valid position to hold")
        await self.reposition(s.lat_deg, s.lon_deg, alt_rel_m)

    async def _prearm_reason(self, since: int, wait_s: float = 0.5) -> str | None:
        """The newest "PreArm"/"Arm" STATUSTEXT among those received since the ``since``-th; the text
        comes by its own path (not MAVSDK's command ack), so it may land a moment after the refusal."""
        deadline = time.monotonic() + wait_s
        while True:
            new = self._statustext_count - since
            texts = [t for _, t in self.statustexts[-new:]] if new > 0 else []
            reason = next((t for t in reversed(texts) if t.startswith(("PreArm", "Arm"))), None)
            if reason is not None or time.monotonic() >= deadline:
                return reason
            await asyncio.sleep(0.02)

    async def set_current_item(self, seq: int) -> None:
        """MISSION_SET_CURRENT through mission_raw (after a reconnect MAVSDK needs a download first)."""
        if self._mission is None or self._loop is None:
            raise LinkError("set_current_item(): not connected")
        mission = self._mission
        for attempt in range(2):
            fut = sdkutil.call_async(self._loop, lambda cb: mission.set_current_mission_item_async(seq, cb),
                                     mission)
            result, _ = await asyncio.wait_for(fut, COMMAND_TIMEOUT_S * 2)
            if result == MissionRawResult.SUCCESS:
                log.info("mission_current_set", seq=seq)
                return
            if result == MissionRawResult.INVALID_ARGUMENT and attempt == 0:
                await self._download()  # MAVSDK only knows the mission count after a transfer
                continue
            raise CommandError(f"set_current_item({seq})", result.name)

    def _require_verified(self, origin: str) -> None:
        if self.last_verified_mission is None or not self.mission_on_vehicle_verified:
            raise MissionError(f"{origin}: the mission on the vehicle is not verified; upload one first")

    async def start_mission(self, first_item: int = 1) -> None:
        """Fly the verified mission from the ground: current item, arm, then AUTO (ArduPlane's order)."""
        self._require_verified("start_mission()")
        await self.set_current_item(first_item)
        await self.arm(prearm_wait_s=self.cfg.arm_timeout_s)
        await self.set_mode(PlaneMode.AUTO)

    async def resume_auto(self, seq: int) -> None:
        """Back to AUTO at item ``seq`` of the verified mission (e.g. after a GUIDED reroute)."""
        self._require_verified("resume_auto()")
        await self.set_current_item(seq)
        await self.set_mode(PlaneMode.AUTO)

    # ------------------------------------------------------------------ companion messages
    async def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT from the companion; texts over 50 characters go out in chunks (MAVLink 2 id/chunk_seq)."""
        if self._wire is None:
            raise LinkError("statustext(): not connected")
        data = text.encode("utf-8", "replace")
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)] or [b""]
        msg_id = 0 if len(chunks) == 1 else (int(time.monotonic() * 1000) % 65535) + 1
        for seq, chunk in enumerate(chunks):
            self._wire.send(mavlink.MAVLink_statustext_message(severity, chunk, msg_id, seq))
        log.info("statustext_sent", text=text, severity=severity)

    def send_distance_sensor(self, orientation: int, range_m: float | None, *, min_m: float = 0.1,
                             max_m: float = 40.0, sensor_id: int = 0,
                             sensor_type: int = mavlink.MAV_DISTANCE_SENSOR_LASER, signal_quality: int = 0) -> None:
        """DISTANCE_SENSOR for one direction; ``None``/inf/beyond max = nothing in range (max + 1 cm)."""
        if orientation not in DISTANCE_ORIENTATIONS:
            raise ValueError(f"send_distance_sensor(): orientation {orientation} is not 0..7, 24 or 25")
        if self._wire is None:
            return
        max_cm = min(65534, round(max_m * 100))
        if range_m is None or not math.isfinite(range_m) or range_m > max_m:
            cur_cm = max_cm + 1
        else:
            cur_cm = max(0, min(max_cm, round(range_m * 100)))
        boot_ms = int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF
        self._wire.send(mavlink.MAVLink_distance_sensor_message(
            boot_ms, round(min_m * 100), max_cm, cur_cm, sensor_type, sensor_id, orientation, 255,
            0.0, 0.0, [0.0, 0.0, 0.0, 0.0], signal_quality))

    # ------------------------------------------------------------------ RC override
    @contextlib.asynccontextmanager
    async def surface_override(self, cmd: SurfaceCommand, duration_s: float, *,
                               rate_hz: float = OVERRIDE_RATE_HZ) -> AsyncIterator[OverrideHandle]:
        """RC_CHANNELS_OVERRIDE (as the GCS id) at ``rate_hz`` for at most ``duration_s``, always released."""
        if self._wire is None:
            raise LinkError("surface_override(): not connected")
        duration_s = max(0.0, min(duration_s, OVERRIDE_MAX_S))
        handle = OverrideHandle(cmd, self.rcmap, time.monotonic() + duration_s)
        self._overrides.add(handle)
        log.info("override_start", pwm=handle.pwm, duration_s=duration_s)
        self._send_override(handle)  # the first frame now, not when the sender task first runs
        sender = self._spawn(self._override_loop(handle, 1.0 / max(1.0, rate_hz)), "override")
        try:
            yield handle
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender
            self._send_release(handle)

    async def _override_loop(self, handle: OverrideHandle, period_s: float) -> None:
        try:
            next_t = time.monotonic()
            while True:
                next_t += period_s
                await asyncio.sleep(max(0.0, next_t - time.monotonic()))
                if time.monotonic() >= handle.deadline or handle.released:
                    break
                self._send_override(handle)
        finally:
            self._send_release(handle)

    def _send_override(self, handle: OverrideHandle) -> None:
        assert self._wire is not None
        sysid = self._wire.autopilot_system_id or 1
        raw = override_channels(handle.pwm)
        self._wire.send(mavlink.MAVLink_rc_channels_override_message(sysid, 1, *raw), as_gcs=True)
        handle.frames_sent += 1

    def _send_release(self, handle: OverrideHandle) -> None:
        if handle.released:
            return
        handle.released = True
        self._overrides.discard(handle)
        if self._wire is None:
            return
        sysid = self._wire.autopilot_system_id or 1
        raw = release_channels(frozenset(handle.channels))
        for _ in range(RELEASE_REPEATS):
            self._wire.send(mavlink.MAVLink_rc_channels_override_message(sysid, 1, *raw), as_gcs=True)
        log.info("override_released", channels=sorted(handle.channels), frames=handle.frames_sent)

    # ------------------------------------------------------------------ missions
    def _apply_timeouts(self, n_items: int) -> float:
        """MAVSDK's per-message timeout for this link; returns a whole-attempt watchdog (s)."""
        wire_s = 120.0 / self.endpoint.bytes_per_s  # one item and its request on the wire
        per_msg_s = max(self.cfg.item_timeout_s, 4.0 * self.rtt_s + 2.0 * wire_s)
        if self._sdk is not None:
            sdkutil.set_mavlink_timeout(self._sdk, per_msg_s)
        per_item_s = max(0.25, 2.0 * self.rtt_s + wire_s)
        return 1.5 + 6.0 * per_msg_s + n_items * per_item_s * 3.0

    async def _cancel_transfers(self) -> None:
        mission = self._mission
        if mission is None:
            return
        for cancel in (mission.cancel_mission_upload, mission.cancel_mission_download):
            with contextlib.suppress(MissionRawError, RuntimeError):
                await self._run_blocking(cancel)
        pending = [f for f in self._transfers if not f.done()]
        if pending:
            await asyncio.wait(pending, timeout=2.0)

    async def _transfer(self, start: Callable[[Callable[..., None]], None], watchdog_s: float,
                        cancel: Callable[[], Any]) -> tuple:
        assert self._loop is not None
        fut = sdkutil.call_async(self._loop, start, self._mission)
        self._transfers.add(fut)
        try:
            return await asyncio.wait_for(asyncio.shield(fut), watchdog_s)
        except TimeoutError:
            with contextlib.suppress(MissionRawError, RuntimeError):
                await self._run_blocking(cancel)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(fut), 2.0)
            return (MissionRawResult.TIMEOUT,)
        except asyncio.CancelledError:
            # Cancelling the task does not stop the C transfer: stop it, or the next one is BUSY.
            with contextlib.suppress(MissionRawError, RuntimeError):
                await self._run_blocking(cancel)
            raise
        finally:
            self._transfers.discard(fut)

    async def _download(self) -> list[MissionItem]:
        if self._mission is None:
            raise LinkError("download_mission(): not connected")
        mission = self._mission
        watchdog = self._apply_timeouts(len(self.last_verified_mission or ()) or 50)
        result = await self._transfer(lambda cb: mission.download_mission_async(cb), watchdog,
                                      mission.cancel_mission_download)
        if result[0] != MissionRawResult.SUCCESS:
            raise LinkError(f"download_mission(): {result[0].name}")
        return list(result[1])

    async def _read_back(self, count: int) -> list[MissionItem]:
        """The ``count`` items just uploaded, read back READ_BACK_BATCH requests at a time (and a
        MISSION_REQUEST_LIST for the count), each batch sent at once: ArduPilot answers every
        MISSION_REQUEST_INT by itself in the 50 Hz loop it arrives in
        (MissionItemProtocol::handle_mission_request_int), where MAVSDK's download asks one item a loop.
        What has not come after a few round trips is asked again once; then MAVSDK's own download
        reads the mission."""
        if self._wire is None or self._loop is None:
            return await self._download()
        sysid = self._wire.autopilot_system_id or 1
        rb = self._reading_back = _ReadBack()
        try:
            for first in range(0, count, READ_BACK_BATCH):
                rb.want = {*range(first, min(count, first + READ_BACK_BATCH))} | ({"count"} if first == 0 else set())
                if not await self._read_back_batch(sysid, rb):
                    log.info("mission_read_back_fallback", items=count, missing=len(rb.missing()))
                    return await self._download()
        finally:
            self._reading_back = None
        if rb.got["count"].count != count:
            return await self._download()  # not what was sent: the whole mission is read, and compared
        return [MissionItem(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3,
                            m.param4, m.x, m.y, m.z, 0) for m in (rb.got[k] for k in range(count))]

    async def _read_back_batch(self, sysid: int, rb: _ReadBack) -> bool:
        assert self._wire is not None
        wait_s = max(0.3, 6.0 * self.rtt_s + len(rb.want) * 150.0 / self.endpoint.bytes_per_s)
        for _ in range(READ_BACK_TRIES):
            missing = rb.missing()
            if not missing:
                return True
            rb.done.clear()
            if "count" in missing:
                self._wire.send(mavlink.MAVLink_mission_request_list_message(sysid, 1, 0))
            for seq in sorted(m for m in missing if m != "count"):
                self._wire.send(mavlink.MAVLink_mission_request_int_message(sysid, 1, seq, 0))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(rb.done.wait(), wait_s)
        return not rb.missing()

    async def verify_mission(self) -> list[Mismatch]:
        """Download and compare with the last verified mission: [] when the vehicle still holds it."""
        if self.last_verified_mission is None:
            raise MissionError("verify_mission(): no verified mission to compare with")
        async with self._upload_lock:
            got = await self._download()
            diffs = compare_missions(self.last_verified_mission, got)
            self.mission_on_vehicle_verified = not diffs
        if diffs:
            log.warning("mission_verify_mismatch", mismatches=[str(d) for d in diffs[:5]])
        return diffs

    async def download_mission(self) -> list[MissionItem]:
        """The mission as the autopilot holds it (item 0 = Home)."""
        async with self._upload_lock:
            return await self._download()

    def adopt_mission(self, items: Sequence[MissionItem]) -> None:
        """The mission just read from the autopilot is the one in force (a restart in flight takes
        over what is flying rather than uploading anew)."""
        self.last_verified_mission = copy_items(items)
        self.mission_on_vehicle_verified = True

    async def upload_mission(self, items: Sequence[MissionItem]) -> UploadResult:
        """Upload, verify by download, retry with backoff; a newer call supersedes this one.

        On failure the last verified mission is restored, and if none can be restored while the
        vehicle flies AUTO it is switched to LOITER: AUTO never runs an unverified mission.
        """
        _check_items(items)
        want = copy_items(items)
        self._upload_gen += 1
        gen = self._upload_gen
        if self._upload_lock.locked():
            log.info("mission_upload_superseding", items=len(want))
            await self._cancel_transfers()
        async with self._upload_lock:
            if gen != self._upload_gen:
                return UploadResult(False, "superseded", len(want), 0, 0.0, 0.0)
            result = await self._upload_attempts(want, gen)
            if not result.verified and result.outcome not in ("superseded", "closed") and gen == self._upload_gen:
                result = replace(result, restored_last_verified=await self._fall_back(want))
        log.info("mission_upload", **result.summary())
        return result

    async def _upload_attempts(self, want: tuple[MissionItem, ...], gen: int) -> UploadResult:
        assert self._mission is not None
        mission = self._mission
        upload_ms = verify_ms = 0.0
        last = UploadResult(False, "failed", len(want), 0, 0.0, 0.0)
        for attempt in range(1, self.cfg.upload_retries + 1):
            if gen != self._upload_gen:
                return replace(last, outcome="superseded", attempts=attempt - 1)
            if self._closed:
                return replace(last, outcome="closed", attempts=attempt - 1, error="link closed")
            if not self._link_ok:
                last = replace(last, outcome="no_link", attempts=attempt, error="no HEARTBEAT from the autopilot")
                await asyncio.sleep(min(2.0, 0.25 * 2 ** attempt))
                continue
            self.mission_on_vehicle_verified = False
            self._mission_nack = None
            self._mission_nacked.clear()
            self._last_request_seq = None
            watchdog = self._apply_timeouts(len(want))
            t0 = time.monotonic()
            items = list(want)
            (res, *_rest) = await self._transfer(lambda cb, items=items: mission.upload_mission_async(items, cb),
                                                 watchdog, mission.cancel_mission_upload)
            upload_ms = (time.monotonic() - t0) * 1000
            if self._closed:
                return UploadResult(False, "closed", len(want), attempt, upload_ms, 0.0, error="link closed")
            if gen != self._upload_gen or res == MissionRawResult.TRANSFER_CANCELLED:
                return UploadResult(False, "superseded", len(want), attempt, upload_ms, 0.0)
            if res == MissionRawResult.SUCCESS:
                t1 = time.monotonic()
                try:
                    got = await self._read_back(len(want))
                except LinkError as exc:
                    last = UploadResult(False, "failed", len(want), attempt, upload_ms, 0.0, error=str(exc))
                else:
                    verify_ms = (time.monotonic() - t1) * 1000
                    diffs = compare_missions(want, got)
                    if not diffs:
                        self.last_verified_mission = want
                        self.mission_on_vehicle_verified = True
                        return UploadResult(True, "verified", len(want), attempt, upload_ms, verify_ms)
                    log.warning("mission_verify_mismatch", attempt=attempt, mismatches=[str(d) for d in diffs[:5]])
                    last = UploadResult(False, "mismatch", len(want), attempt, upload_ms, verify_ms,
                                        mismatches=tuple(diffs))
            elif res in _REJECTIONS or self._mission_nack is not None:
                await self._await_mission_nack()
                reason = res.name
                if self._mission_nack is not None:
                    entry = mavlink.enums["MAV_MISSION_RESULT"].get(self._mission_nack)
                    reason = entry.name if entry else f"MAV_MISSION_RESULT {self._mission_nack}"
                seq = self._last_request_seq
                log.warning("mission_item_rejected", seq=seq, reason=reason,
                            command=want[seq].command if seq is not None and seq < len(want) else None)
                return UploadResult(False, "rejected", len(want), attempt, upload_ms, 0.0, rejected_seq=seq,
                                    rejected_reason=reason, error=f"item {seq} rejected: {reason}")
            else:
                last = UploadResult(False, "timeout" if res == MissionRawResult.TIMEOUT else "failed", len(want),
                                    attempt, upload_ms, 0.0, error=res.name)
            log.warning("mission_upload_retry", attempt=attempt, outcome=last.outcome, error=last.error)
            if attempt < self.cfg.upload_retries:
                await asyncio.sleep(0.2 * 2 ** (attempt - 1))
        return last

    async def _await_mission_nack(self, wait_s: float = 0.5) -> None:
        """MAVSDK's rejection and our parse of the MISSION_ACK behind it reach the loop by two threads, in
        either order: give the ACK a moment, so the reason named is the autopilot's own."""
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._mission_nacked.wait(), wait_s)

    async def _fall_back(self, failed: tuple[MissionItem, ...]) -> bool:
        """After a failed upload: put the last verified mission back; LOITER if AUTO would fly garbage."""
        restored = False
        last = self.last_verified_mission
        if last is not None and compare_missions(last, failed) and self._link_ok:
            result = await self._upload_attempts(last, self._upload_gen)
            restored = result.verified
            log.info("mission_fallback", restored=restored, items=len(last))
        if not restored and self._state.custom_mode == PlaneMode.AUTO and self._link_ok:
            log.error("mission_unverified_in_auto", action="LOITER")
            with contextlib.suppress(LinkError, TimeoutError):
                await self.set_mode(PlaneMode.LOITER)
        return restored


@dataclass
class _ReadBack:
    """A batched read-back: the answers so far (by seq, and "count"), the batch awaited, set when it is in."""

    got: dict[Any, Any] = field(default_factory=dict)
    want: set[Any] = field(default_factory=set)
    done: asyncio.Event = field(default_factory=asyncio.Event)

    def missing(self) -> set[Any]:
        return self.want - self.got.keys()


_RUNNING_STATES = frozenset({mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL,
                             mavlink.MAV_STATE_EMERGENCY})
_BOOTING_STATES = frozenset({mavlink.MAV_STATE_UNINIT, mavlink.MAV_STATE_BOOT, mavlink.MAV_STATE_CALIBRATING})


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _valid_position(p: Any) -> bool:
    alt = p.absolute_altitude_m
    return (_finite(p.latitude_deg, p.longitude_deg) and abs(p.latitude_deg) <= 90.0
            and abs(p.longitude_deg) <= 180.0 and (not math.isfinite(alt) or abs(alt) < 100_000.0))


def _valid_attitude(a: Any) -> bool:
    return _finite(a.roll_deg, a.pitch_deg, a.yaw_deg) and abs(a.roll_deg) <= 180.0 and abs(a.pitch_deg) <= 90.0


def _valid_velocity(v: Any) -> bool:
    return _finite(v.north_m_s, v.east_m_s, v.down_m_s) and max(abs(v.north_m_s), abs(v.east_m_s)) < 500.0


def _valid_fw(fw: Any) -> bool:
    return (_finite(fw.airspeed_m_s) and 0.0 <= fw.airspeed_m_s < 500.0
            and (not math.isfinite(fw.heading_deg) or -360.0 <= fw.heading_deg <= 720.0))


def _check_items(items: Sequence[MissionItem]) -> None:
    if not items:
        raise ValueError("upload_mission(): no items")
    seqs = [it.seq for it in items]
    if seqs != list(range(len(items))):
        raise ValueError("upload_mission(): items must be numbered 0..N-1 (use missions.renumber)")
    if sum(1 for it in items if it.current) != 1:
        raise ValueError("upload_mission(): exactly one item must have current = 1")
