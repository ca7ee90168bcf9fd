"""SimAutopilot: the built-in ArduPlane-like autopilot, serving MAVLink 2 (ardupilotmega) over UDP/TCP.

It runs in its own thread with its own clock, so it behaves like a separate vehicle whatever the
caller's event loop does. It reproduces what ArduPlane SITL behind MAVProxy does where pathguard
touches it (see ../shared notes on ArduPlane and the sources cited below):
- HEARTBEAT (fixed wing, ArduPilot, Plane custom_mode) always at 1 Hz; every other stream only
  once requested (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM) or on MAV_CMD_REQUEST_MESSAGE.
- Boots in MANUAL; position reads 0,0 and arming fails until the warm-up is over.
- Mission protocol as libraries/GCS_MAVLink/MissionItemProtocol.cpp: MISSION_COUNT is answered
  with the deprecated MISSION_REQUEST, items are accepted as MISSION_ITEM_INT or MISSION_ITEM and
  written in place as they arrive (a NACK leaves a partial mission), requests are repeated after
  1 s and the upload cancelled after 8 s of silence; seq 0 always reads back as Home.
- Commands as ArduPlane/GCS_Mavlink.cpp: DO_SET_MODE, MISSION_START (AUTO), DO_REPOSITION
  (COMMAND_INT and COMMAND_LONG), DO_SET_MISSION_CURRENT, DO_CHANGE_SPEED, arm/disarm,
  RC_CHANNELS_OVERRIDE only from MAV_GCS_SYSID (GCS_Common.cpp handle_rc_channels_override).
- GCS failsafe (FS_GCS_ENABL, FS_LONG_TIMEOUT, FS_LONG_ACTN) from heartbeats of MAV_GCS_SYSID
  only, so a companion that never claims the GCS id cannot mask a lost GCS.
Flight and telemetry timestamps run on simulated time (``speedup`` × wall time); link timers
(heartbeat, protocol timeouts, RC_OVERRIDE_TIME, FS_LONG_TIMEOUT, warm-up, link silence) run
on wall time, because the peers on the other end do.
"""

from __future__ import annotations

import asyncio
import math
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard.flight_model import Wind
from pathguard.geodesy import LocalFrame
from pathguard.logs import get_logger
from pathguard.sim.mission import GLOBAL_FRAMES, MissionItem
from pathguard.sim.params import Params
from pathguard.sim.scenario import VehicleSpec
from pathguard.sim.transport import Peer, Transport
from pathguard.sim.vehicle import NAV_MODES, SEV_CRITICAL, SEV_INFO, SEV_WARNING, Mode, Vehicle

log = get_logger("sim.autopilot")

DEFAULT_HOME = (-35.363261, 149.165230, 584.0)  # ArduPilot SITL's CMAC
PHYSICS_DT_S = 0.02
MAX_STEPS_PER_TICK = 250
MIN_STREAM_WALL_S = 0.02  # no stream faster than 50 Hz of wall time, whatever the speedup
HEARTBEAT_WALL_S = 1.0
UPLOAD_TIMEOUT_S = 8.0  # MissionItemProtocol upload_timeout_ms
REQUEST_RESEND_S = 1.0  # MissionItemProtocol wp_recv_timeout_ms
DEFAULT_STREAM_HZ = 4.0
# ArduPlane's main loop runs at 50 Hz (SCHED_LOOP_RATE) and answers one mission-protocol message per
# loop: SITL's uploads take ~21 ms per item each way at speedup 1, scaling with its speedup.
ITEM_PACING_S = 0.02
FIRMWARE_VERSION = (4, 5, 7)
AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1

CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)

# REQUEST_DATA_STREAM groups, as ArduPlane/GCS_Mavlink.cpp lists them (the modelled subset).
STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT",
                                              "NAV_CONTROLLER_OUTPUT"),
    mavlink.MAV_DATA_STREAM_RC_CHANNELS: ("RC_CHANNELS",),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT",),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "EXTENDED_SYS_STATE"),
}


@dataclass(frozen=True)
class SimTruth:
    """The simulated aircraft as it really is (no sensor error, no link)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    alt_rel_m: float
    e_m: float
    n_m: float
    heading_deg: float
    roll_deg: float
    pitch_deg: float
    groundspeed_m_s: float
    airspeed_m_s: float
    climb_m_s: float
    mode: int
    armed: bool
    on_ground: bool
    mission_current: int
    sim_time_s: float
    time_boot_ms: int
    ready: bool


@dataclass(frozen=True)
class StatusText:
    sysid: int
    compid: int
    severity: int
    text: str


class ReceivedLog(Counter):
    """How many messages of each name arrived, plus the last of each (``last``) and the last
    DISTANCE_SENSOR per orientation (``distance_sensor``)."""

    def __init__(self) -> None:
        super().__init__()
        self.last: dict[str, Any] = {}
        self.distance_sensor: dict[int, Any] = {}
        self.bad = 0  # undecodable frames (bad CRC, bad prefix, truncated)
        self.unknown = 0  # well-formed frames with message ids the dialect does not know


@dataclass
class _Upload:
    peer_key: object
    sysid: int
    compid: int
    count: int
    next_seq: int
    last_rx_wall: float
    last_req_wall: float
    stalled: bool = False


class SimAutopilot:
    """The built-in simulated ArduPlane. ``start()`` runs it in a background thread."""

    def __init__(self, mavlink: str = "udpout:127.0.0.1:14550", *, scenario: Any = None, speedup: float = 1.0,
                 sysid: int = 1, warmup_s: float = 2.0, seed: int = 0,
                 home: tuple[float, float, float] | None = None, prearm_s: float = 0.0,
                 item_pacing_s: float = ITEM_PACING_S) -> None:
        if speedup <= 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        if isinstance(scenario, str | Path):
            from pathguard.sim.scenario import load_scenario
            scenario = load_scenario(scenario)
        self.url = mavlink
        self.scenario = scenario
        self.speedup = float(speedup)
        self.sysid = sysid
        self.warmup_s = warmup_s
        self.prearm_s = prearm_s  # wall s after warm-up that arming is still refused (real SITL: ~15-20 s)
        self.item_pacing_s = item_pacing_s  # simulated s between mission-protocol answers (ArduPlane: one loop)
        self._deferred: list[tuple[float, Callable[[], None]]] = []  # (simulated time due, send)
        self.seed = seed
        if home is None:
            home = scenario.home.as_tuple() if scenario is not None else DEFAULT_HOME
        self.home = (float(home[0]), float(home[1]), float(home[2]))
        self.frame = LocalFrame(*self.home)
        self.statustexts: list[StatusText] = []
        self.received = ReceivedLog()
        self._controls: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._transport: Transport | None = None
        self._boot(first=True)
        self._truth = self._snapshot()

    # -- lifecycle -----------------------------------------------------------------------------

    def start(self) -> SimAutopilot:
        if self._thread is not None:
            return self
        self._transport = Transport(self.url)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sim-autopilot", daemon=True)
        self._thread.start()
        log.info("sim_autopilot_started", url=self.url, address=self.local_address, speedup=self.speedup,
                 sysid=self.sysid, home=self.home)
        return self

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._thread = None
        if self._transport is not None:
            self._transport.close()
        log.info("sim_autopilot_stopped", sim_time_s=round(self._truth.sim_time_s, 3))

    def __enter__(self) -> SimAutopilot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    async def __aenter__(self) -> SimAutopilot:
        return self.start()

    async def __aexit__(self, *exc: object) -> None:
        await asyncio.get_running_loop().run_in_executor(None, self.stop)

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound socket (useful with ``udpin:127.0.0.1:0`` or ``tcpin:127.0.0.1:0``)."""
        return self._transport.local_address if self._transport is not None else None

    # -- read-only truth -----------------------------------------------------------------------

    @property
    def truth(self) -> SimTruth:
        return self._truth

    @property
    def world(self) -> Any:
        """The scenario's obstacles (an empty World without a scenario)."""
        from pathguard.sim.world import World

        return self.scenario.make_world() if self.scenario is not None else World()

    @property
    def sim_time_s(self) -> float:
        return self._truth.sim_time_s

    def mission_items(self) -> list[MissionItem]:
        """The stored mission as a download would return it (item 0 = Home)."""
        with self._lock:
            return list(self._vehicle.mission)

    @property
    def params(self) -> dict[str, float]:
        with self._lock:
            return dict(self._vehicle.params.values)

    def wait_until(self, predicate: Callable[[SimTruth], bool], timeout_s: float) -> bool:
        """Block until ``predicate(truth)`` holds (True) or ``timeout_s`` of wall time passes (False)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while not predicate(self._truth):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(min(left, 0.05))
        return True

    async def async_wait_until(self, predicate: Callable[[SimTruth], bool], timeout_s: float) -> bool:
        """``wait_until`` without blocking the event loop."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self._truth):
            if time.monotonic() >= deadline:
                return False
            await asyncio.sleep(0.01)
        return True

    # -- fault hooks and pilot actions (thread-safe; applied by the simulator thread) ----------

    def set_link_silent(self, seconds: float | bool) -> None:
        """Stop sending and receiving: ``True`` until ``False``, or for ``seconds`` of wall time."""
        if seconds is True:
            until = math.inf
        elif seconds is False:
            until = 0.0
        else:
            until = time.monotonic() + float(seconds)
        self._control(lambda: setattr(self, "_silent_until", until))

    def reject_mission_item(self, seq: int, result: int | None = mavlink.MAV_MISSION_ERROR, count: int = 1) -> None:
        """The next ``count`` uploads fail at item ``seq``: NACKed with ``result``, or, with ``None``,
        the vehicle stops answering that upload so the client times out."""
        self._control(lambda: setattr(self, "_reject", (seq, result, max(1, count))))

    def reboot(self, down_s: float = 1.0) -> None:
        """Restart the autopilot: silent for ``down_s``, mission and stream requests lost, warm-up
        again, back in MANUAL; an airborne aircraft keeps flying (a watchdog reset keeps it armed)."""
        self._control(lambda: self._boot(first=False, down_s=down_s))

    def set_mode(self, custom_mode: int) -> None:
        """A mode change by the pilot (RC mode switch), not over MAVLink."""
        self._control(lambda: self._vehicle.set_mode(custom_mode, "rc"))

    def set_param(self, name: str, value: float) -> None:
        self._control(lambda: self._vehicle.params.set(name, value))

    def send_statustext(self, text: str, severity: int = SEV_INFO) -> None:
        self._control(lambda: self._vehicle.text(severity, text))

    def _control(self, fn: Callable[[], None]) -> None:
        if self._thread is None:
            with self._lock:
                fn()
                self._publish()
        else:
            self._controls.put(fn)

    # -- the simulator thread ------------------------------------------------------------------

    def _boot(self, first: bool, down_s: float = 0.0) -> None:
        now = time.monotonic()
        self._deferred = []  # answers still due die with the old boot
        sc = self.scenario
        overrides = sc.vehicle.param_overrides() if sc is not None else {}
        params = Params({**overrides, "MAV_SYSID": self.sysid})
        if first:
            wind = sc.wind.make(self.seed) if sc is not None else Wind(seed=self.seed)
            heading = sc.initial_heading_deg() if sc is not None else 0.0
            airframe = sc.vehicle if sc is not None else VehicleSpec()
            self._vehicle = Vehicle(self.frame, params, wind, heading,
                                    takeoff_airspeed_m_s=airframe.takeoff_airspeed_m_s,
                                    takeoff_climb_m_s=airframe.takeoff_climb_m_s)
            self._sim_time = 0.0
            self._silent_until = 0.0
            self._reject: tuple[int, int | None, int] | None = None  # seq, result, uploads left
        else:
            old = self._vehicle
            airborne = not old.state.on_ground
            params.values.update(old.params.values)  # parameters live in EEPROM
            self._vehicle = Vehicle(self.frame, params, old.wind, 0.0, takeoff_airspeed_m_s=old.takeoff_airspeed_m_s,
                                    takeoff_climb_m_s=old.takeoff_climb_m_s)
            self._vehicle.state = old.state
            self._vehicle.armed = airborne and old.armed
            self._vehicle.time_s = old.time_s
            self._silent_until = max(self._silent_until, now + down_s)
            log.info("sim_autopilot_reboot", airborne=airborne, sim_time_s=round(self._sim_time, 3))
        # time_boot_ms counts from the moment it boots again, not through the silence before it.
        self._boot_sim_time = self._sim_time + down_s * self.speedup
        self._boot_wall = now + down_s
        self._streams: dict[str, float] = {}  # message name -> interval (sim s)
        self._next_sim: dict[str, float] = {}
        self._last_wall: dict[str, float] = {}
        self._last_heartbeat_wall = -math.inf
        self._upload: _Upload | None = None
        self._ready_announced = False
        self._last_gcs_wall: float | None = None
        self._gcs_failsafe = False
        self._warned: set[str] = set()
        self._sender = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=AUTOPILOT_COMPID)
        v = FIRMWARE_VERSION
        self._vehicle.text(SEV_INFO, f"ArduPlane V{v[0]}.{v[1]}.{v[2]} (pathguard sim)")

    @property
    def _ready(self) -> bool:
        return time.monotonic() - self._boot_wall >= self.warmup_s

    def _run(self) -> None:
        last = time.monotonic()
        acc = 0.0
        lagging = False
        assert self._transport is not None
        try:
            while not self._stop.is_set():
                timeout = max(0.0005, min(0.01, (PHYSICS_DT_S - acc) / self.speedup))
                self._transport.poll(timeout, self._on_message)
                now = time.monotonic()
                with self._lock:
                    while True:
                        try:
                            self._controls.get_nowait()()
                        except queue.Empty:
                            break
                    acc += (now - last) * self.speedup
                    last = now
                    steps = 0
                    while acc >= PHYSICS_DT_S and steps < MAX_STEPS_PER_TICK:
                        self._vehicle.step(PHYSICS_DT_S, now)
                        self._sim_time += PHYSICS_DT_S
                        acc -= PHYSICS_DT_S
                        steps += 1
                    if acc >= PHYSICS_DT_S:
                        if not lagging:
                            log.warning("sim_autopilot_lagging", speedup=self.speedup)
                            lagging = True
                        acc = 0.0
                    self._service(now)
                    self._publish()
        except Exception:
            log.exception("sim_autopilot_crashed")
            raise

    def _publish(self) -> None:
        self._truth = self._snapshot()
        self._changed.notify_all()

    def _snapshot(self) -> SimTruth:
        st, v = self._vehicle.state, self._vehicle
        lat, lon, alt = self.frame.to_geodetic((st.e_m, st.n_m, st.u_m))
        return SimTruth(
            float(lat), float(lon), float(alt), st.u_m, st.e_m, st.n_m, math.degrees(st.heading_rad) % 360.0,
            math.degrees(st.roll_rad), math.degrees(st.pitch_rad), st.groundspeed_m_s, st.airspeed_m_s,
            st.climb_m_s, int(v.mode), v.armed, st.on_ground, v.mission_index, self._sim_time,
            self._time_boot_ms(), self._ready)

    def _time_boot_ms(self) -> int:
        return int(max(0.0, self._sim_time - self._boot_sim_time) * 1000.0)

    # -- periodic output -----------------------------------------------------------------------

    def _silent(self, now: float) -> bool:
        return now < self._silent_until

    def _service(self, now: float) -> None:
        v = self._vehicle
        if self._ready and not self._ready_announced:
            self._ready_announced = True
            v.text(SEV_INFO, "EKF3 IMU0 is using GPS")
            self._send_now("HOME_POSITION")
        self._check_gcs_failsafe(now)
        self._service_deferred()
        self._service_upload(now)
        self._drain_events()
        if self._silent(now):
            return
        if now - self._last_heartbeat_wall >= HEARTBEAT_WALL_S:
            self._last_heartbeat_wall = now
            self._send(self._heartbeat())
        for name, interval in self._streams.items():
            due = self._sim_time >= self._next_sim.get(name, 0.0)
            if due and now - self._last_wall.get(name, -1.0) >= MIN_STREAM_WALL_S:
                self._next_sim[name] = self._sim_time + interval
                self._last_wall[name] = now
                self._send_now(name)

    def _drain_events(self) -> None:
        v = self._vehicle
        events, v.events = v.events, []
        for ev in events:
            kind = ev[0]
            if kind == "text":
                self._send(self._sender.statustext_encode(ev[1], ev[2].encode()[:50]))
            elif kind == "reached":
                self._send(self._sender.mission_item_reached_encode(ev[1]))
                log.debug("sim_mission_item_reached", seq=ev[1])
            elif kind == "current":
                self._send_now("MISSION_CURRENT")
            elif kind == "mode":
                log.info("sim_mode_changed", mode=Mode(ev[1]).name, reason=ev[2])
                self._send(self._heartbeat())

    def _send(self, msg: Any) -> None:
        if self._transport is None or self._silent(time.monotonic()):
            return
        try:
            buf = msg.pack(self._sender)
        except Exception as exc:  # a field out of range must not stop the vehicle
            log.warning("sim_pack_failed", msg=msg.get_type(), error=str(exc))
            return
        self._sender.seq = (self._sender.seq + 1) % 256
        self._transport.send(buf)

    def _send_now(self, name: str) -> bool:
        builder = _BUILDERS.get(name)
        if builder is None:
            return False
        msg = builder(self)
        if msg is not None:
            self._send(msg)
        return True

    def _heartbeat(self) -> Any:
        v = self._vehicle
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if v.mode in (Mode.MANUAL, Mode.TRAINING, Mode.ACRO):
            base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif v.mode in NAV_MODES:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:
            base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if v.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if not self._ready:
            status = mavlink.MAV_STATE_CALIBRATING
        elif self._gcs_failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        elif not v.state.on_ground:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        return self._sender.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             base, int(v.mode), status, 3)

    # -- failsafe ------------------------------------------------------------------------------

    def _check_gcs_failsafe(self, now: float) -> None:
        """ArduPlane/events.cpp + system.cpp: the long failsafe fires only if the GCS was seen."""
        v, p = self._vehicle, self._vehicle.params
        if not p["FS_GCS_ENABL"] or self._last_gcs_wall is None:
            return
        lost = now - self._last_gcs_wall > p["FS_LONG_TIMEOUT"]
        if lost and not self._gcs_failsafe and v.armed:
            self._gcs_failsafe = True
            v.text(SEV_CRITICAL, "Failsafe. Long event on: type=3/reason=5")
            action = int(p["FS_LONG_ACTN"])
            if action == 0 and v.mode == Mode.AUTO:
                return
            if action in (2, 3):
                v.set_mode(Mode.FBWA, "gcs_failsafe")
            else:
                v.set_mode(Mode.RTL, "gcs_failsafe")
        elif not lost and self._gcs_failsafe:
            self._gcs_failsafe = False
            v.text(SEV_WARNING, "Long failsafe cleared")

    # -- input ---------------------------------------------------------------------------------

    def _on_message(self, peer: Peer, msg: Any) -> None:
        now = time.monotonic()
        name = msg.get_type()
        with self._lock:
            if name == "BAD_DATA":
                if isinstance(msg, mavlink.MAVLink_unknown):
                    self.received.unknown += 1
                else:
                    self.received.bad += 1
                return
            if isinstance(msg, mavlink.MAVLink_unknown) or name.startswith("UNKNOWN"):
                self.received.unknown += 1
                return
            if self._silent(now):
                return
            self.received[name] += 1
            self.received.last[name] = msg
            handler = _HANDLERS.get(name)
            if handler is None:
                return
            try:
                handler(self, peer, msg, now)
            except Exception as exc:  # hostile field values are counted, never fatal
                self.received.bad += 1
                log.warning("sim_message_rejected", msg=name, error=str(exc))

    def _for_us(self, msg: Any, component: bool = True) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and (not component or tc in (0, AUTOPILOT_COMPID))

    def _on_heartbeat(self, peer: Peer, msg: Any, now: float) -> None:
        if msg.get_srcSystem() == int(self._vehicle.params["MAV_GCS_SYSID"]):
            self._last_gcs_wall = now

    def _on_statustext(self, peer: Peer, msg: Any, now: float) -> None:
        text = msg.text.decode(errors="replace") if isinstance(msg.text, bytes) else str(msg.text)
        self.statustexts.append(StatusText(msg.get_srcSystem(), msg.get_srcComponent(), msg.severity, text))

    def _on_distance_sensor(self, peer: Peer, msg: Any, now: float) -> None:
        self.received.distance_sensor[msg.orientation] = msg

    def _on_rc_override(self, peer: Peer, msg: Any, now: float) -> None:
        gcs = int(self._vehicle.params["MAV_GCS_SYSID"])
        if msg.get_srcSystem() != gcs or not self._for_us(msg, component=False):
            return  # GCS_Common.cpp: "Only accept control from our gcs"
        self._last_gcs_wall = now  # an override counts as the GCS being there (sysid_myggcs_seen)
        values = [getattr(msg, f"chan{i}_raw", 65535) for i in range(1, 19)]
        self._vehicle.rc.apply(values, now)

    def _on_set_mode(self, peer: Peer, msg: Any, now: float) -> None:
        if msg.target_system != self.sysid:
            return
        ok = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and self._vehicle.set_mode(msg.custom_mode)
        result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED
        self._send(self._sender.command_ack_encode(mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                   msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_request_data_stream(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        groups = list(STREAM_GROUPS) if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL else [msg.req_stream_id]
        for group in groups:
            for name in STREAM_GROUPS.get(group, ()):
                if msg.start_stop and msg.req_message_rate > 0:
                    self._streams[name] = 1.0 / msg.req_message_rate
                else:
                    self._streams.pop(name, None)

    # -- parameters ------------------------------------------------------------------------------

    def _param_value(self, name: str) -> Any:
        p = self._vehicle.params
        value = p.get(name)
        return self._sender.param_value_encode(name.encode()[:16], float(value), p.type_of(name), len(p.names),
                                               p.index_of(name))

    def _on_param_request_list(self, peer: Peer, msg: Any, now: float) -> None:
        if self._for_us(msg, component=False):
            for name in self._vehicle.params.names:
                self._send(self._param_value(name))

    def _on_param_request_read(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg, component=False):
            return
        p = self._vehicle.params
        if msg.param_index >= 0:
            if msg.param_index < len(p.names):
                self._send(self._param_value(p.names[msg.param_index]))
            return
        name = _text(msg.param_id)
        if p.canonical(name) is not None:
            self._send(self._param_value(name))

    def _on_param_set(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg, component=False):
            return
        name = _text(msg.param_id)
        if math.isfinite(msg.param_value) and self._vehicle.params.set(name, msg.param_value):
            self._send(self._param_value(name))

    # -- commands --------------------------------------------------------------------------------

    def _ack(self, msg: Any, command: int, result: int) -> None:
        self._send(self._sender.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command_long(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        c = msg.command
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        if c == mavlink.MAV_CMD_DO_REPOSITION:
            # GCS_Common.cpp converts COMMAND_LONG to COMMAND_INT; relative altitude, float degrees.
            result = self._reposition(params, params[4], params[5], mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT)
        else:
            result = self._command(c, params, msg)
        if result is not None:
            self._ack(msg, c, result)

    def _on_command_int(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        c = msg.command
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        if c == mavlink.MAV_CMD_DO_REPOSITION:
            result = self._reposition(params, msg.x / 1e7, msg.y / 1e7, msg.frame)
        elif c == mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            result = self._change_altitude(msg.z, msg.frame)
        else:
            result = self._command(c, params, msg)
        if result is not None:
            self._ack(msg, c, result)

    def _rel_alt(self, z: float, frame: int) -> float | None:
        if not math.isfinite(z):
            return None
        if frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
            return z - self.home[2]
        return z

    def _reposition(self, params: tuple, lat: float, lon: float, frame: int) -> int:
        if not self._ready:
            return mavlink.MAV_RESULT_FAILED
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180) or (
                lat == 0 and lon == 0):
            return mavlink.MAV_RESULT_DENIED
        if frame not in GLOBAL_FRAMES:
            return mavlink.MAV_RESULT_DENIED
        flags = int(params[1]) if math.isfinite(params[1]) else 0
        ccw = math.isfinite(params[3]) and params[3] != 0
        radius = params[2] if math.isfinite(params[2]) else 0.0
        ok = self._vehicle.reposition(lat, lon, self._rel_alt(params[6], frame), ccw,
                                      bool(flags & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), radius)
        return mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED

    def _change_altitude(self, z: float, frame: int) -> int:
        if self._vehicle.mode != Mode.GUIDED:
            return mavlink.MAV_RESULT_FAILED
        if frame not in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL) or z in (-1.0, 0.0):
            return mavlink.MAV_RESULT_DENIED
        alt = self._rel_alt(z, frame)
        if alt is None:
            return mavlink.MAV_RESULT_DENIED
        self._vehicle.change_altitude(alt)
        return mavlink.MAV_RESULT_ACCEPTED

    def _command(self, c: int, p: tuple, msg: Any) -> int | None:
        v = self._vehicle
        A, F, D, U = (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_DENIED,
                      mavlink.MAV_RESULT_UNSUPPORTED)
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = int(p[1]) == 21196
            if p[0] == 1 and not force and self._ready and time.monotonic() - self._boot_wall < (
                    self.warmup_s + self.prearm_s):
                ok, why = False, "PreArm: Accels inconsistent"  # seen on ArduPlane SITL after Home is set
            elif p[0] == 1:
                ok, why = v.arm(self._ready or force)
            else:
                ok, why = v.disarm(force)
            if not ok:
                v.text(SEV_CRITICAL, why)
            else:
                # At once, as for a mode change: SITL's 1 Hz heartbeat runs on its own clock, so at a speedup
                # the armed state shows within a fraction of a simulated second, not one wall second.
                self._send(self._heartbeat())
            return A if ok else F
        if c == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return D
            return A if v.set_mode(int(p[1])) else F
        if c == mavlink.MAV_CMD_MISSION_START:
            v.set_mode(Mode.AUTO)
            return A
        if c == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return A if v.set_current(int(p[0])) else F
        if c == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if v.mode not in (Mode.AUTO, Mode.GUIDED):
                return F  # ignored outside GUIDED/AUTO (GCS_MAVLINK_Plane::handle_command_long_packet)
            return A if v.change_speed(p[1], int(p[0])) else F
        if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            v.set_mode(Mode.RTL)
            return A
        if c == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            v.set_mode(Mode.LOITER)
            return A
        if c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]), p[1])
        if c == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = _ID_TO_NAME.get(int(p[0]))
            if name is None:
                return F
            interval = self._streams.get(name)
            us = int(interval * 1e6) if interval else -1
            self._send(self._sender.message_interval_encode(int(p[0]), us))
            return A
        if c == mavlink.MAV_CMD_REQUEST_MESSAGE:
            name = _ID_TO_NAME.get(int(p[0]))
            if name == "HOME_POSITION" and not self._ready:
                return F
            if name is None:
                return U
            self._ack(msg, c, A)
            self._send_now(name)
            return None
        if c == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(msg, c, A)
            self._send_now("AUTOPILOT_VERSION")
            return None
        if c == mavlink.MAV_CMD_GET_HOME_POSITION:
            if not self._ready:
                return F
            self._ack(msg, c, A)
            self._send_now("HOME_POSITION")
            return None
        if c == mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if int(p[0]) != 1:
                return U
            self._ack(msg, c, A)
            self._controls.put(lambda: self._boot(first=False, down_s=1.0))
            return None
        return U

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        name = _ID_TO_NAME.get(msg_id)
        if name is None or name not in _BUILDERS:
            return mavlink.MAV_RESULT_FAILED
        if interval_us < 0:
            self._streams.pop(name, None)
        elif interval_us == 0:
            self._streams[name] = 1.0 / DEFAULT_STREAM_HZ
        else:
            self._streams[name] = interval_us / 1e6
        self._next_sim[name] = 0.0
        return mavlink.MAV_RESULT_ACCEPTED

    # -- mission protocol ------------------------------------------------------------------------

    def _mission_ack(self, sysid: int, compid: int, result: int, mission_type: int = 0) -> None:
        self._send(self._sender.mission_ack_encode(sysid, compid, result, mission_type))

    def _on_mission_count(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if mtype != mavlink.MAV_MISSION_TYPE_MISSION:
            self._mission_ack(*src, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        up = self._upload
        if up is not None and (up.sysid, up.compid) != src:
            self._mission_ack(*src, mavlink.MAV_MISSION_DENIED)
            return
        if msg.count > 700:
            self._mission_ack(*src, mavlink.MAV_MISSION_NO_SPACE)
            return
        v = self._vehicle
        if msg.count == 0:
            self._upload = None
            v.clear_mission()
            self._mission_ack(*src, mavlink.MAV_MISSION_ACCEPTED)
            return
        # truncate(packet): a shorter mission cuts the stored one at once; items replace in place.
        if msg.count < len(v.mission):
            v.replace_mission(v.mission[: max(1, msg.count)])
        self._upload = _Upload(peer.key, src[0], src[1], msg.count, 0, now, now)
        self._request_next()

    def _paced(self, send: Callable[[], None]) -> None:
        """Send on a later main-loop tick, as ArduPlane answers the mission protocol (ITEM_PACING_S)."""
        if self.item_pacing_s <= 0:
            send()
        else:
            self._deferred.append((self._sim_time + self.item_pacing_s, send))

    def _service_deferred(self) -> None:
        if not self._deferred:
            return
        due = [d for d in self._deferred if d[0] <= self._sim_time]
        if due:
            self._deferred = [d for d in self._deferred if d[0] > self._sim_time]
            for _, send in due:
                send()

    def _request_next(self) -> None:
        up = self._upload
        if up is None or up.stalled:
            return
        up.last_req_wall = time.monotonic()
        seq = up.next_seq

        def send() -> None:
            if self._upload is up and up.next_seq == seq and not up.stalled:
                # ArduPlane asks with the deprecated MISSION_REQUEST, never MISSION_REQUEST_INT.
                self._send(self._sender.mission_request_encode(up.sysid, up.compid, seq, 0))

        self._paced(send)

    def _service_upload(self, now: float) -> None:
        up = self._upload
        if up is None:
            return
        if now - up.last_rx_wall > UPLOAD_TIMEOUT_S:
            self._upload = None
            self._mission_ack(up.sysid, up.compid, mavlink.MAV_MISSION_OPERATION_CANCELLED)
            log.info("sim_mission_upload_timed_out", received=up.next_seq, count=up.count)
        elif now - up.last_req_wall > REQUEST_RESEND_S:
            self._request_next()

    def _on_mission_item(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "MISSION_ITEM" and "item" not in self._warned:
            self._warned.add("item")
            self._vehicle.text(SEV_WARNING, "got MISSION_ITEM; GCS should send MISSION_ITEM_INT")
        try:
            item = MissionItem.from_msg(msg)
        except (TypeError, ValueError, OverflowError):
            self._mission_ack(*src, mavlink.MAV_MISSION_INVALID)
            return
        if item.current == 2:
            self._guided_item(item, src)
            return
        if item.current == 3:
            _, alt = self._vehicle.item_position(item)
            self._vehicle.change_altitude(alt)
            self._mission_ack(*src, mavlink.MAV_MISSION_ACCEPTED)
            return
        up = self._upload
        if up is None or up.stalled:
            return
        if item.seq != up.next_seq:
            self._mission_ack(*src, mavlink.MAV_MISSION_INVALID_SEQUENCE)
            return
        if src != (up.sysid, up.compid):
            self._mission_ack(*src, mavlink.MAV_MISSION_DENIED)
            return
        if self._reject is not None and self._reject[0] == item.seq:
            _, result, left = self._reject
            self._reject = (item.seq, result, left - 1) if left > 1 else None
            if result is None:
                up.stalled = True  # say nothing more; the client's own timeout fires
            else:
                self._upload = None
                self._mission_ack(*src, result)
            log.info("sim_mission_item_rejected", seq=item.seq, result=result)
            return
        v = self._vehicle
        if item.seq == 0:
            pass  # seq 0 is Home: what was sent there is dropped (AP_Mission keeps Home at 0)
        elif item.seq < len(v.mission):
            v.mission[item.seq] = item
        else:
            v.mission.append(item)
        up.last_rx_wall = now
        up.next_seq += 1
        if up.next_seq >= up.count:
            self._upload = None
            self._mission_ack(*src, mavlink.MAV_MISSION_ACCEPTED)
            log.info("sim_mission_uploaded", count=up.count)
            if v.mission_index >= len(v.mission):
                v.mission_index = len(v.mission) - 1
        else:
            self._request_next()

    def _guided_item(self, item: MissionItem, src: tuple[int, int]) -> None:
        # GCS_Common.cpp handle_mission_item: current == 2 is a guided "goto", only in GUIDED
        # (Plane::handle_guided_request).
        v = self._vehicle
        ok = False
        if v.mode == Mode.GUIDED and item.frame in GLOBAL_FRAMES:
            _, alt = v.item_position(item)
            ok = v.reposition(item.lat_deg, item.lon_deg, alt, item.param3 < 0, change_mode=False)
        self._mission_ack(*src, mavlink.MAV_MISSION_ACCEPTED if ok else mavlink.MAV_MISSION_ERROR)

    def _on_mission_request_list(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        mtype = getattr(msg, "mission_type", 0)
        count = len(self._vehicle.mission) if mtype == 0 else 0
        self._send(self._sender.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), count, mtype))

    def _on_mission_request(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        is_int = msg.get_type() == "MISSION_REQUEST_INT"
        if self._upload is not None and is_int:
            self._mission_ack(*src, mavlink.MAV_MISSION_DENIED)
            return
        mission = self._vehicle.mission
        if getattr(msg, "mission_type", 0) != 0 or not 0 <= msg.seq < len(mission):
            if is_int:
                self._send(self._sender.mission_count_encode(*src, len(mission), 0))
            self._mission_ack(*src, mavlink.MAV_MISSION_INVALID_SEQUENCE)
            return
        it = mission[msg.seq]
        current = 1 if msg.seq == self._vehicle.mission_index else 0
        if is_int:
            self._paced(lambda: self._send(self._sender.mission_item_int_encode(
                *src, it.seq, it.frame, it.command, current, it.autocontinue, it.param1, it.param2, it.param3,
                it.param4, it.x, it.y, it.z, 0)))
            return
        if "request" not in self._warned:
            self._warned.add("request")
            self._vehicle.text(SEV_WARNING, "got MISSION_REQUEST; use MISSION_REQUEST_INT!")
        x, y = (it.lat_deg, it.lon_deg) if it.frame in GLOBAL_FRAMES else (float(it.x), float(it.y))
        self._paced(lambda: self._send(self._sender.mission_item_encode(
            *src, it.seq, it.frame, it.command, current, it.autocontinue, it.param1, it.param2, it.param3, it.param4,
            x, y, it.z, 0)))

    def _on_mission_clear_all(self, peer: Peer, msg: Any, now: float) -> None:
        if not self._for_us(msg):
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if getattr(msg, "mission_type", 0) != 0:
            self._mission_ack(*src, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)
            return
        if self._upload is not None:
            self._mission_ack(*src, mavlink.MAV_MISSION_ERROR)
            return
        self._vehicle.clear_mission()
        self._mission_ack(*src, mavlink.MAV_MISSION_ACCEPTED)

    def _on_mission_set_current(self, peer: Peer, msg: Any, now: float) -> None:
        if self._for_us(msg) and self._vehicle.set_current(msg.seq):
            self._send_now("MISSION_CURRENT")


# -- telemetry builders ---------------------------------------------------------------------------

def _b_sys_status(ap: SimAutopilot) -> Any:
    sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mavlink.MAV_SYS_STATUS_SENSOR_GPS
               | mavlink.MAV_SYS_STATUS_AHRS)
    health = sensors if ap._ready else sensors & ~(mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS)
    return ap._sender.sys_status_encode(sensors, sensors, health, 150, 12600, 500, 90, 0, 0, 0, 0, 0, 0)


def _b_gps_raw_int(ap: SimAutopilot) -> Any:
    t = ap._snapshot()
    st = ap._vehicle.state
    if not ap._ready:
        return ap._sender.gps_raw_int_encode(int(ap._sim_time * 1e6), 1, 0, 0, 0, 65535, 65535, 0, 65535, 0)
    cog = round(math.degrees(math.atan2(st.ve_m_s, st.vn_m_s)) % 360.0 * 100) % 36000
    return ap._sender.gps_raw_int_encode(int(ap._sim_time * 1e6), 3, _e7(t.lat_deg), _e7(t.lon_deg),
                                         int(t.alt_amsl_m * 1000), 121, 200, int(st.groundspeed_m_s * 100), cog, 10)


def _b_global_position_int(ap: SimAutopilot) -> Any:
    t = ap._snapshot()
    st = ap._vehicle.state
    if not ap._ready:
        return ap._sender.global_position_int_encode(t.time_boot_ms, 0, 0, 0, 0, 0, 0, 0, 65535)
    return ap._sender.global_position_int_encode(
        t.time_boot_ms, _e7(t.lat_deg), _e7(t.lon_deg), int(t.alt_amsl_m * 1000), int(t.alt_rel_m * 1000),
        int(st.vn_m_s * 100), int(st.ve_m_s * 100), int(-st.climb_m_s * 100), int(t.heading_deg * 100) % 36000)


def _b_attitude(ap: SimAutopilot) -> Any:
    st = ap._vehicle.state
    yaw = (st.heading_rad + math.pi) % (2 * math.pi) - math.pi
    yawspeed = 9.80665 * math.tan(st.roll_rad) / max(st.airspeed_m_s, 0.1) if not st.on_ground else 0.0
    return ap._sender.attitude_encode(ap._time_boot_ms(), st.roll_rad, st.pitch_rad, yaw, 0.0, 0.0, yawspeed)


def _b_vfr_hud(ap: SimAutopilot) -> Any:
    t = ap._snapshot()
    throttle = 0 if not ap._vehicle.armed else 45
    return ap._sender.vfr_hud_encode(t.airspeed_m_s, t.groundspeed_m_s, int(t.heading_deg) % 360, throttle,
                                     t.alt_amsl_m, t.climb_m_s)


def _b_home_position(ap: SimAutopilot) -> Any:
    if not ap._ready:
        return None
    lat, lon, alt = ap.home
    return ap._sender.home_position_encode(_e7(lat), _e7(lon), int(alt * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                           0.0, 0.0, 0.0, int(ap._sim_time * 1e6))


def _b_mission_current(ap: SimAutopilot) -> Any:
    v = ap._vehicle
    if len(v.mission) <= 1:
        state = mavlink.MISSION_STATE_NO_MISSION
    elif v.mode == Mode.AUTO and v.mission_started:
        state = mavlink.MISSION_STATE_ACTIVE
    elif v.mission_started:
        state = mavlink.MISSION_STATE_PAUSED
    else:
        state = mavlink.MISSION_STATE_NOT_STARTED
    mode = 1 if v.mode == Mode.AUTO else 0
    return ap._sender.mission_current_encode(v.mission_index, len(v.mission), state, mode)


def _b_nav_controller_output(ap: SimAutopilot) -> Any:
    v, st = ap._vehicle, ap._vehicle.state
    target = v._active_target()
    de, dn = target.target_en[0] - st.e_m, target.target_en[1] - st.n_m
    bearing = int(math.degrees(math.atan2(de, dn))) % 360
    return ap._sender.nav_controller_output_encode(math.degrees(st.roll_rad), math.degrees(st.pitch_rad), bearing,
                                                   bearing, min(65535, int(math.hypot(de, dn))),
                                                   target.alt_m - st.u_m, 0.0, 0.0)


def _b_system_time(ap: SimAutopilot) -> Any:
    return ap._sender.system_time_encode(int(time.time() * 1e6), ap._time_boot_ms())


def _b_extended_sys_state(ap: SimAutopilot) -> Any:
    landed = mavlink.MAV_LANDED_STATE_ON_GROUND if ap._vehicle.state.on_ground else mavlink.MAV_LANDED_STATE_IN_AIR
    return ap._sender.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)


def _b_rc_channels(ap: SimAutopilot) -> Any:
    v = ap._vehicle
    timeout = v.params["RC_OVERRIDE_TIME"]
    active = v.rc.active(time.monotonic(), timeout if timeout >= 0 else 0.0)
    chans = [active.get(i, 1500 if i != 3 else 1100) for i in range(1, 19)]
    return ap._sender.rc_channels_encode(ap._time_boot_ms(), 16, *chans, 255)


def _b_autopilot_version(ap: SimAutopilot) -> Any:
    major, minor, patch = FIRMWARE_VERSION
    sw = (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
    return ap._sender.autopilot_version_encode(CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5740,
                                               0x5047_5349_4D00 + ap.sysid)


_BUILDERS: dict[str, Callable[[SimAutopilot], Any]] = {
    "SYS_STATUS": _b_sys_status,
    "GPS_RAW_INT": _b_gps_raw_int,
    "GLOBAL_POSITION_INT": _b_global_position_int,
    "ATTITUDE": _b_attitude,
    "VFR_HUD": _b_vfr_hud,
    "HOME_POSITION": _b_home_position,
    "MISSION_CURRENT": _b_mission_current,
    "NAV_CONTROLLER_OUTPUT": _b_nav_controller_output,
    "SYSTEM_TIME": _b_system_time,
    "EXTENDED_SYS_STATE": _b_extended_sys_state,
    "RC_CHANNELS": _b_rc_channels,
    "AUTOPILOT_VERSION": _b_autopilot_version,
    "HEARTBEAT": lambda ap: ap._heartbeat(),
}
_ID_TO_NAME = {getattr(mavlink, f"MAVLINK_MSG_ID_{n}"): n for n in _BUILDERS}

_HANDLERS: dict[str, Callable[[SimAutopilot, Peer, Any, float], None]] = {
    "HEARTBEAT": SimAutopilot._on_heartbeat,
    "STATUSTEXT": SimAutopilot._on_statustext,
    "DISTANCE_SENSOR": SimAutopilot._on_distance_sensor,
    "RC_CHANNELS_OVERRIDE": SimAutopilot._on_rc_override,
    "SET_MODE": SimAutopilot._on_set_mode,
    "REQUEST_DATA_STREAM": SimAutopilot._on_request_data_stream,
    "PARAM_REQUEST_LIST": SimAutopilot._on_param_request_list,
    "PARAM_REQUEST_READ": SimAutopilot._on_param_request_read,
    "PARAM_SET": SimAutopilot._on_param_set,
    "COMMAND_LONG": SimAutopilot._on_command_long,
    "COMMAND_INT": SimAutopilot._on_command_int,
    "MISSION_COUNT": SimAutopilot._on_mission_count,
    "MISSION_ITEM": SimAutopilot._on_mission_item,
    "MISSION_ITEM_INT": SimAutopilot._on_mission_item,
    "MISSION_REQUEST_LIST": SimAutopilot._on_mission_request_list,
    "MISSION_REQUEST": SimAutopilot._on_mission_request,
    "MISSION_REQUEST_INT": SimAutopilot._on_mission_request,
    "MISSION_CLEAR_ALL": SimAutopilot._on_mission_clear_all,
    "MISSION_SET_CURRENT": SimAutopilot._on_mission_set_current,
}


def _e7(deg: float) -> int:
    return round(deg * 1e7)


def _text(value: Any) -> str:
    if isinstance(value, bytes):
        value = value.decode(errors="replace")
    return str(value).rstrip("\x00")

