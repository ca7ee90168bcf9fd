"""The simulated ArduPlane without its radio: modes, mission execution, RC input, flight model.

Behaviour follows ArduPlane where pathguard touches it (sources named at each rule):
- AUTO runs the stored mission from item 1 (seq 0 is Home), reports every completed item
  (ArduPlane/commands_logic.cpp verify_command_callback → MISSION_ITEM_REACHED, also for DO_
  items) and, at the end, "Mission complete, changing mode to RTL" (Plane::exit_mission_callback).
- A waypoint is complete inside its acceptance radius (param2, else WP_RADIUS) or once past the
  line through it perpendicular to the leg (Plane::verify_nav_wp, past_interval_finish_line).
- GUIDED, LOITER and RTL circle their target at WP_LOITER_RAD (Plane::update_loiter); a DO_REPOSITION
  with a radius (param3 over 1 m) circles its point at that (ModeGuided::set_radius_and_direction).
- The bank is capped by the airspeed near AIRSPEED_MIN, 25 degrees at it, when STALL_PREVENTION is set
  (Plane::update_load_factor).
- RC input (RC_CHANNELS_OVERRIDE) drives FBWA/STABILIZE/MANUAL directly (mode_fbwa.cpp:
  bank = roll·ROLL_LIMIT, pitch from the pitch stick) and is mixed into AUTO/GUIDED/LOITER/RTL
  when STICK_MIXING = 1 (Plane::stabilize_stick_mixing_fbw); throttle above half nudges the
  airspeed in auto-throttle modes (THROTTLE_NUDGE).
Link-facing timers (RC_OVERRIDE_TIME) count wall time, because the peers that refresh them live
in wall time; everything that flies counts simulated time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from pathguard import flight_model as flight
from pathguard.ardupilot import TKOFF_THROTTLE_RANGE, PlaneMode
from pathguard.flight_model import AircraftState, Demand, Limits, Wind
from pathguard.geodesy import LocalFrame
from pathguard.sim.mission import (
    ABSOLUTE_ALT_FRAMES,
    DO_CHANGE_SPEED,
    NAV_COMMANDS,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_TO_ALT,
    NAV_LOITER_TURNS,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
    home_item,
)
from pathguard.sim.params import Params

ALT_GAIN_PER_S = 0.5
RC_TRIM, RC_HALF_RANGE, RC_MIN = 1500, 400, 1100
RC_DEADZONE = 30
SEV_INFO, SEV_WARNING, SEV_CRITICAL = (mavlink.MAV_SEVERITY_INFO, mavlink.MAV_SEVERITY_WARNING,
                                       mavlink.MAV_SEVERITY_CRITICAL)


Mode = PlaneMode  # the simulator speaks ArduPlane's mode numbers


NAV_MODES = {Mode.AUTO, Mode.RTL, Mode.LOITER, Mode.GUIDED, Mode.CIRCLE, Mode.TAKEOFF}
ALT_HOLD_MODES = {Mode.FBWB, Mode.CRUISE}


@dataclass
class NavTarget:
    """What the vehicle is flying now: a leg to a point, a circle, a takeoff or a landing."""

    kind: str  # "wp", "loiter", "takeoff", "land", "idle"
    target_en: tuple[float, float] = (0.0, 0.0)
    prev_en: tuple[float, float] = (0.0, 0.0)
    alt_m: float = 0.0
    radius_m: float = 40.0
    clockwise: bool = True
    accept_m: float = 0.0
    seq: int = -1
    command: int = 0
    param1: float = 0.0
    loiter_angle_rad: float = 0.0  # accumulated on the circle, for LOITER_TURNS / LOITER_TIME
    loiter_last_bearing: float | None = None
    loiter_time_s: float = 0.0
    heading_rad: float = 0.0
    # False: flown straight at the target from wherever the aircraft is (A = current_loc in every
    # AP_L1_Control::update_waypoint), as ArduPlane flies the first waypoint after a takeoff, a mode
    # change or a MISSION_SET_CURRENT; True: along the leg from prev_en.
    crosstrack: bool = True
    last_nu: float = 0.0  # AP_L1_Control's _last_Nu on this leg


class RcInput:
    """RC channels with ArduPilot's override rules (GCS_Common.cpp handle_rc_channels_override):
    channels 1-8: 65535 ignores, 0 releases, anything else overrides; channels 9-18: 0 and 65535
    ignore, 65534 releases. An override lapses RC_OVERRIDE_TIME after its last refresh
    (RC_Channels::has_active_overrides / override timeout)."""

    def __init__(self) -> None:
        self._override: dict[int, tuple[int, float]] = {}

    def apply(self, values: list[int], now_wall: float) -> None:
        for i, v in enumerate(values, start=1):
            if i <= 8:
                if v == 65535:
                    continue
                if v == 0:
                    self._override.pop(i, None)
                else:
                    self._override[i] = (v, now_wall)
            else:
                if v in (0, 65535):
                    continue
                if v == 65534:
                    self._override.pop(i, None)
                else:
                    self._override[i] = (v, now_wall)

    def clear(self) -> None:
        self._override.clear()

    def pwm(self, channel: int, now_wall: float, timeout_s: float) -> int | None:
        entry = self._override.get(channel)
        if entry is None:
            return None
        pwm, t = entry
        if timeout_s > 0 and now_wall - t > timeout_s:
            del self._override[channel]
            return None
        return pwm

    def active(self, now_wall: float, timeout_s: float) -> dict[int, int]:
        out = {}
        for ch in list(self._override):
            pwm = self.pwm(ch, now_wall, timeout_s)
            if pwm is not None:
                out[ch] = pwm
        return out


@dataclass(frozen=True)
class Sticks:
    roll: float = 0.0  # -1..1, right positive
    pitch: float = 0.0  # -1..1, nose-up positive (norm_input as mode_fbwa reads it)
    throttle: float = 0.5  # 0..1
    any_override: bool = False


LIFTOFF_FRACTION = 0.69  # of the takeoff airspeed: SITL's plane leaves the ground at ~20 m/s


class Vehicle:
    """One simulated ArduPlane: call ``step(dt, now_wall)``; drain ``events`` for the radio."""

    def __init__(self, frame: LocalFrame, params: Params, wind: Wind, heading_deg: float = 0.0, *,
                 takeoff_airspeed_m_s: float = 29.0, takeoff_climb_m_s: float = 7.5) -> None:
        self.frame = frame
        # The airframe at full throttle, as NAV_TAKEOFF flies it (past AIRSPEED_MAX and TECS_CLMB_MAX).
        self.takeoff_airspeed_m_s = takeoff_airspeed_m_s
        self.takeoff_climb_m_s = takeoff_climb_m_s
        self.params = params
        self.wind = wind
        self.state = AircraftState(heading_rad=math.radians(heading_deg) % (2 * math.pi))
        self.mode = Mode.MANUAL
        self.armed = False
        self.rc = RcInput()
        self.mission: list[MissionItem] = [home_item(frame.lat_deg, frame.lon_deg, frame.alt_m)]
        self.mission_index = 0
        self.mission_started = False
        self.next_wp_crosstrack = False  # Plane starts a mission without cross-tracking
        self.nav = NavTarget("idle")
        self.guided = NavTarget("idle")
        self.loiter = NavTarget("idle")
        self.airspeed_target_m_s = params["AIRSPEED_CRUISE"]
        self.events: list[tuple] = []
        self.time_s = 0.0
        self._nav_due_s = 0.0  # toward the next 10 Hz navigate tick
        self._wall = 0.0

    # -- public control ------------------------------------------------------------------------

    def text(self, severity: int, text: str) -> None:
        self.events.append(("text", severity, text))

    def set_mode(self, mode: int, reason: str = "gcs") -> bool:
        try:
            new = Mode(mode)
        except ValueError:
            return False
        old = self.mode
        if new == old:
            return True  # Plane::set_mode: already in that mode, nothing is re-entered
        self.mode = new
        self.airspeed_target_m_s = self.params["AIRSPEED_CRUISE"]  # Mode::enter: new_airspeed_cm = -1
        self.next_wp_crosstrack = False  # Mode::enter: "don't cross-track when starting a mission"
        if new == Mode.AUTO:
            self._start_or_resume()
        elif new == Mode.LOITER or new == Mode.CIRCLE:
            self._loiter_here()
        elif new == Mode.RTL:
            self._setup_rtl()
        elif new == Mode.GUIDED:
            # Entering GUIDED without a target circles the current position (ModeGuided::_enter).
            self.guided = self._circle_at((self.state.e_m, self.state.n_m), self.state.u_m)
        elif new == Mode.TAKEOFF:
            self.nav = NavTarget("takeoff", alt_m=50.0, heading_rad=self.state.heading_rad)
        if old != new:
            self.events.append(("mode", int(new), reason))
        return True

    def arm(self, ready: bool) -> tuple[bool, str]:
        if not ready:
            return False, "PreArm: AHRS: waiting for home"
        if not self.armed:
            self.armed = True
            self.text(SEV_INFO, "Throttle armed")
        return True, ""

    def disarm(self, force: bool) -> tuple[bool, str]:
        if not self.state.on_ground and not force:
            return False, "Disarm: vehicle is flying"
        if self.armed:
            self.armed = False
            self.text(SEV_INFO, "Throttle disarmed")
        return True, ""

    def replace_mission(self, items: list[MissionItem]) -> None:
        """Store a new mission; seq 0 always reads back as Home (AP_Mission::write_home_to_storage).
        Uploading while flying AUTO keeps executing the current command from RAM."""
        home = self.mission[0]
        self.mission = [home, *(it.with_seq(i) for i, it in enumerate(items[1:], start=1))]
        if self.mission_index >= len(self.mission):
            self.mission_index = max(0, len(self.mission) - 1)

    def clear_mission(self) -> None:
        self.mission = self.mission[:1]
        self.mission_index = 0
        self.mission_started = False
        if self.mode == Mode.AUTO:
            self._mission_complete()

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: jump; AUTO restarts that command."""
        if not 0 <= seq < len(self.mission):
            return False
        seq = max(1, seq) if len(self.mission) > 1 else 0
        self.mission_index = seq
        self.mission_started = True
        self.events.append(("current", seq))
        self.next_wp_crosstrack = False  # GCS_MAVLINK_Plane::handle_mission_set_current
        if self.mode == Mode.AUTO:
            self._start_command(seq, prev_en=(self.state.e_m, self.state.n_m))
        return True

    def reposition(self, lat_deg: float, lon_deg: float, alt_rel_m: float | None, ccw: bool,
                   change_mode: bool, radius_m: float = 0.0) -> bool:
        """MAV_CMD_DO_REPOSITION / guided MISSION_ITEM (current=2): accepted with the CHANGE_MODE
        flag or while already in GUIDED (GCS_MAVLINK_Plane::handle_command_int_do_reposition); a radius
        over 1 m is the circle flown round the point (ModeGuided::set_radius_and_direction), else
        WP_LOITER_RAD (Plane::update_loiter)."""
        if not (change_mode or self.mode == Mode.GUIDED):
            return False
        en = self.frame.en(lat_deg, lon_deg)
        alt = self.state.u_m if alt_rel_m is None else alt_rel_m
        if self.mode != Mode.GUIDED:
            self.set_mode(Mode.GUIDED)
        self.guided = self._circle_at((float(en[0]), float(en[1])), alt, clockwise=not ccw,
                                      radius_m=radius_m if radius_m > 1.0 else None)
        return True

    def change_altitude(self, alt_rel_m: float) -> None:
        for target in (self.guided, self.nav, self.loiter):
            target.alt_m = alt_rel_m

    def change_speed(self, speed_m_s: float, speed_type: int = 0) -> bool:
        """DO_CHANGE_SPEED as Plane::do_change_speed: airspeed inside [AIRSPEED_MIN, AIRSPEED_MAX] or -2
        (back to AIRSPEED_CRUISE); anything else is refused. Type 1 sets a minimum groundspeed (not modelled)."""
        if speed_type == 1:
            return True
        if speed_type != 0:
            return False
        if speed_m_s == -2.0:
            self.airspeed_target_m_s = self.params["AIRSPEED_CRUISE"]
            return True
        if not self.params["AIRSPEED_MIN"] <= speed_m_s <= self.params["AIRSPEED_MAX"]:
            return False
        self.airspeed_target_m_s = speed_m_s
        return True

    # -- simulation ----------------------------------------------------------------------------

    def step(self, dt: float, now_wall: float) -> None:
        self.time_s += dt
        self._wall = now_wall
        sticks = self._sticks(now_wall)
        demand = self._demand(sticks, dt)
        wind = self.wind.step(dt)
        flight.step(self.state, demand, self._limits(), wind if not self.state.on_ground else (0.0, 0.0), dt,
                    flight.eas2tas(self.frame.alt_m + self.state.u_m, flight.SITL_WARMER_K))
        self._nav_due_s += dt
        if self._nav_due_s >= flight.NAV_TICK_S - 1e-9:  # Plane::navigate's rate: one waypoint verified a tick
            self._nav_due_s %= flight.NAV_TICK_S
            if self.mode == Mode.AUTO and self.armed:
                self._verify()

    def _limits(self) -> Limits:
        p = self.params
        if self._taking_off():  # the climb as steep with TKOFF_OPTIONS: TECS trades the airspeed for it
            return Limits(math.radians(p["ROLL_LIMIT_DEG"]), self.takeoff_climb_m_s, p["TECS_SINK_MAX"],
                          p["AIRSPEED_MIN"], max(p["AIRSPEED_MAX"], self.takeoff_airspeed_m_s),
                          bool(p["STALL_PREVENTION"]))
        return Limits(math.radians(p["ROLL_LIMIT_DEG"]), p["TECS_CLMB_MAX"], p["TECS_SINK_MAX"],
                      p["AIRSPEED_MIN"], p["AIRSPEED_MAX"], bool(p["STALL_PREVENTION"]))

    def _taking_off(self) -> bool:
        return self.mode in (Mode.AUTO, Mode.TAKEOFF) and self.nav.kind == "takeoff"

    def _takeoff_by_tecs(self) -> bool:
        """TKOFF_OPTIONS bit 0 with an airspeed sensor, above TKOFF_LVL_ALT: TECS flies the takeoff climb at the
        airspeed asked (AIRSPEED_CRUISE or DO_CHANGE_SPEED's) within the throttle range, not at full throttle
        (``Plane::takeoff_calc_throttle``)."""
        p = self.params
        return bool(int(p["TKOFF_OPTIONS"]) & TKOFF_THROTTLE_RANGE) and p["ARSPD_USE"] > 0 \
            and not self.state.on_ground and self.state.u_m >= p["TKOFF_LVL_ALT"]

    def _sticks(self, now_wall: float) -> Sticks:
        p = self.params
        timeout = p["RC_OVERRIDE_TIME"]
        active = self.rc.active(now_wall, timeout if timeout >= 0 else 0.0)
        if not active:
            return Sticks()

        def norm(ch: float) -> float:
            pwm = active.get(int(ch))
            return 0.0 if pwm is None else max(-1.0, min(1.0, (pwm - RC_TRIM) / RC_HALF_RANGE))

        thr_pwm = active.get(int(p["RCMAP_THROTTLE"]))
        throttle = 0.5 if thr_pwm is None else max(0.0, min(1.0, (thr_pwm - RC_MIN) / (2 * RC_HALF_RANGE)))
        return Sticks(norm(p["RCMAP_ROLL"]), norm(p["RCMAP_PITCH"]), throttle, True)

    def _pitch_from_stick(self, stick: float) -> float:
        p = self.params
        if stick > 0:
            return stick * math.radians(p["PTCH_LIM_MAX_DEG"])
        return -stick * math.radians(p["PTCH_LIM_MIN_DEG"])

    def _demand(self, sticks: Sticks, dt: float) -> Demand:
        st, p = self.state, self.params
        limit = math.radians(p["ROLL_LIMIT_DEG"])
        if not self.armed:
            return Demand(0.0, -p["TECS_SINK_MAX"], 0.0)
        if self.mode not in NAV_MODES:
            bank = sticks.roll * limit
            if self.mode in ALT_HOLD_MODES:
                climb = sticks.pitch * p["TECS_CLMB_MAX"]
                speed = self.airspeed_target_m_s
            else:
                # Pitch attitude sets the flight path; throttle off trim adds or removes energy.
                pitch = self._pitch_from_stick(sticks.pitch)
                climb = st.airspeed_m_s * math.sin(pitch) + (sticks.throttle - 0.5) * p["TECS_CLMB_MAX"]
                speed = self.airspeed_target_m_s
            return Demand(bank, climb, speed)

        target = self._active_target()
        if st.on_ground:
            if target.kind == "takeoff":  # full throttle down the runway (takeoff_calc_throttle)
                return Demand(0.0, self.takeoff_climb_m_s, self.takeoff_airspeed_m_s, takeoff_roll=True,
                              liftoff_m_s=LIFTOFF_FRACTION * self.takeoff_airspeed_m_s)
            return Demand(0.0, p["TECS_CLMB_MAX"], self.airspeed_target_m_s)
        bank, climb = self._guidance(target, dt)
        trading = target.kind == "takeoff" and self._takeoff_by_tecs()
        taking_off = target.kind == "takeoff" and not trading
        speed = self.takeoff_airspeed_m_s if taking_off else self.airspeed_target_m_s
        if sticks.any_override:
            mixing = int(p["STICK_MIXING"])
            if mixing == 1:
                roll_in = _dz(sticks.roll)
                if abs(roll_in) > 0.5:
                    roll_in = 3 * roll_in - math.copysign(1.0, roll_in)
                bank = max(-limit, min(limit, bank + roll_in * limit))
                pitch_in = _dz(sticks.pitch)
                climb += st.airspeed_m_s * math.sin(self._pitch_from_stick(pitch_in))
            elif mixing == 2:
                bank = sticks.roll * limit if abs(_dz(sticks.roll)) > 0 else bank
            if p["THROTTLE_NUDGE"] and sticks.throttle > 0.5 and target.kind != "takeoff":
                speed += (sticks.throttle - 0.5) / 0.5 * (p["AIRSPEED_MAX"] - speed)
        return Demand(bank, climb, speed, full_throttle=taking_off, trading=trading)

    def _active_target(self) -> NavTarget:
        if self.mode == Mode.AUTO:
            return self.nav
        if self.mode == Mode.GUIDED:
            return self.guided
        if self.mode == Mode.TAKEOFF and self.nav.kind == "takeoff":
            return self.nav
        return self.loiter

    def _guidance(self, target: NavTarget, dt: float) -> tuple[float, float]:
        st, p = self.state, self.params
        l1 = flight.l1_distance_m(st.groundspeed_m_s, p["NAVL1_PERIOD"], p["NAVL1_DAMPING"])
        pos = (st.e_m, st.n_m)
        if target.kind == "takeoff":
            # Wings level on the takeoff heading, full climb (Plane::takeoff_calc_roll).
            if st.u_m >= target.alt_m:
                return 0.0, 0.0
            # Full throttle, the climb held to what the pitch limit allows at this airspeed.
            pitch_max = math.radians(p["PTCH_LIM_MAX_DEG"])
            return 0.0, min(self.takeoff_climb_m_s, st.airspeed_m_s * math.sin(pitch_max))
        if target.kind in ("wp", "land"):
            bank, target.last_nu = flight.l1_waypoint_bank(st, target.prev_en if target.crosstrack else pos,
                                                           target.target_en, l1, p["NAVL1_DAMPING"], target.last_nu)
        elif target.kind == "loiter":
            bank, target.last_nu = flight.l1_loiter_bank(st, target.target_en, target.radius_m, target.clockwise, l1,
                                                         p["NAVL1_PERIOD"], p["NAVL1_DAMPING"], target.last_nu)
            self._track_loiter_angle(target, dt)
        else:
            bank = 0.0
        climb = ALT_GAIN_PER_S * (target.alt_m - st.u_m)
        if target.kind == "land":
            dist = math.hypot(target.target_en[0] - pos[0], target.target_en[1] - pos[1])
            glide_alt = target.alt_m + dist * 0.08
            climb = ALT_GAIN_PER_S * (min(glide_alt, st.u_m) - st.u_m) - 0.3
        return bank, climb

    def _track_loiter_angle(self, target: NavTarget, dt: float) -> None:
        st = self.state
        de, dn = st.e_m - target.target_en[0], st.n_m - target.target_en[1]
        if math.hypot(de, dn) > target.radius_m * 1.3 + 5.0:
            target.loiter_last_bearing = None
            return
        bearing = math.atan2(de, dn)
        if target.loiter_last_bearing is not None:
            delta = (bearing - target.loiter_last_bearing + math.pi) % (2 * math.pi) - math.pi
            target.loiter_angle_rad += delta if target.clockwise else -delta
        target.loiter_last_bearing = bearing
        target.loiter_time_s += dt

    # -- mission -------------------------------------------------------------------------------

    def item_position(self, item: MissionItem) -> tuple[tuple[float, float], float]:
        """ENU east/north and altitude above Home of an item (0,0 means here, as in AP_Mission)."""
        if item.x == 0 and item.y == 0:
            en = (self.state.e_m, self.state.n_m)
        else:
            v = self.frame.en(item.lat_deg, item.lon_deg)
            en = (float(v[0]), float(v[1]))
        alt = item.z - self.frame.alt_m if item.frame in ABSOLUTE_ALT_FRAMES else item.z
        return en, alt

    def _start_or_resume(self) -> None:
        if len(self.mission) <= 1:
            self._mission_complete()
            return
        if not self.mission_started or self.mission_index < 1:
            self.mission_index = 1
            self.mission_started = True
        self.events.append(("current", self.mission_index))
        self._start_command(self.mission_index, prev_en=(self.state.e_m, self.state.n_m))

    def _start_command(self, seq: int, prev_en: tuple[float, float] | None = None) -> None:
        # Commands without navigation complete at once and the next one starts (AP_Mission::update).
        for _ in range(len(self.mission) + 1):
            if seq >= len(self.mission):
                self._mission_complete()
                return
            item = self.mission[seq]
            if item.command in NAV_COMMANDS:
                break
            if item.command == DO_CHANGE_SPEED:
                self.change_speed(item.param2, int(item.param1))
            self._reached(seq)
            seq += 1
            self.mission_index = seq
            if seq < len(self.mission):
                self.events.append(("current", seq))
        else:
            return
        prev = prev_en if prev_en is not None else (
            self.nav.target_en if self.nav.kind in ("wp", "loiter", "land") else (self.state.e_m, self.state.n_m))
        en, alt = self.item_position(item)
        p = self.params
        radius = abs(item.param3) if item.param3 else p["WP_LOITER_RAD"]
        clockwise = item.param3 >= 0 if item.param3 else p["WP_LOITER_RAD"] >= 0
        if item.command == NAV_TAKEOFF:
            self.nav = NavTarget("takeoff", alt_m=item.z, seq=seq, command=item.command,
                                 heading_rad=self.state.heading_rad)
        elif item.command == NAV_WAYPOINT:
            accept = item.param2 if item.param2 > 0 else p["WP_RADIUS"]
            # Plane::set_next_WP: without cross-tracking the leg starts where the aircraft is, and the next one tracks.
            crosstrack, self.next_wp_crosstrack = self.next_wp_crosstrack, True
            if not crosstrack:
                prev = (self.state.e_m, self.state.n_m)
            prev = flight.leg_start((self.state.e_m, self.state.n_m), prev, en)
            self.nav = NavTarget("wp", en, prev, alt, accept_m=accept, seq=seq, command=item.command,
                                 crosstrack=crosstrack)
        elif item.command == NAV_RETURN_TO_LAUNCH:
            # Plane::start_command: set_mode(mode_rtl, ModeReason::MISSION_CMD), seen on SITL as RTL at the item.
            rtl_alt = p["RTL_ALTITUDE"] if p["RTL_ALTITUDE"] >= 0 else self.state.u_m
            self.nav = NavTarget("loiter", (0.0, 0.0), prev, rtl_alt, abs(p["WP_LOITER_RAD"]),
                                 p["WP_LOITER_RAD"] >= 0, seq=seq, command=item.command)
            self.set_mode(Mode.RTL, "mission")
        elif item.command == NAV_LAND:
            prev = flight.leg_start((self.state.e_m, self.state.n_m), prev, en)
            self.nav = NavTarget("land", en, prev, 0.0, seq=seq, command=item.command)
        else:
            self.nav = NavTarget("loiter", en, prev, alt, radius, clockwise, seq=seq,
                                 command=item.command, param1=item.param1)

    def _verify(self) -> None:
        nav, st = self.nav, self.state
        pos = (st.e_m, st.n_m)
        done = False
        if nav.kind == "takeoff":
            done = not st.on_ground and st.u_m >= nav.alt_m - 0.05
            if done:
                self.text(SEV_INFO, f"Takeoff complete at {st.u_m:.2f}m")
                self.next_wp_crosstrack = False  # Plane::verify_takeoff
        elif nav.kind == "wp":
            dist = math.hypot(nav.target_en[0] - pos[0], nav.target_en[1] - pos[1])
            if dist <= nav.accept_m:
                self.text(SEV_INFO, f"Reached waypoint #{nav.seq} dist {round(dist)}m")
                done = True
            elif flight.passed_finish_line(pos, nav.prev_en, nav.target_en):
                self.text(SEV_INFO, f"Passed waypoint #{nav.seq} dist {round(dist)}m")
                done = True
        elif nav.kind == "land":
            done = st.on_ground
            if done:
                self.text(SEV_INFO, "Landed")
                self.armed = False
        elif nav.kind == "loiter":
            dist = math.hypot(nav.target_en[0] - pos[0], nav.target_en[1] - pos[1])
            if nav.command == NAV_RETURN_TO_LAUNCH:
                done = dist <= nav.radius_m * 1.05 + 2.0
                if done:
                    self.text(SEV_INFO, "Reached RTL location")
            elif nav.command == NAV_LOITER_TURNS:
                done = nav.loiter_angle_rad >= 2 * math.pi * max(nav.param1, 0.0)
            elif nav.command == NAV_LOITER_TIME:
                done = nav.loiter_time_s >= nav.param1
            elif nav.command == NAV_LOITER_TO_ALT:
                done = abs(st.u_m - nav.alt_m) < 1.0 and dist <= nav.radius_m * 1.3 + 5.0
            elif nav.command == NAV_LOITER_UNLIM:
                done = False
        if done:
            self._reached(nav.seq)
            nxt = nav.seq + 1
            self.mission_index = nxt
            if nxt < len(self.mission):
                self.events.append(("current", nxt))
                self._start_command(nxt)
            else:
                self._mission_complete()

    def _reached(self, seq: int) -> None:
        self.events.append(("reached", seq))

    def _mission_complete(self) -> None:
        self.mission_started = False
        self.mission_index = 0
        if self.mode == Mode.AUTO:
            self.text(SEV_INFO, "Mission complete, changing mode to RTL")
            self.set_mode(Mode.RTL, "mission_end")

    def _circle_at(self, en: tuple[float, float], alt: float, clockwise: bool | None = None,
                   radius_m: float | None = None) -> NavTarget:
        rad = self.params["WP_LOITER_RAD"]
        cw = rad >= 0 if clockwise is None else clockwise
        return NavTarget("loiter", en, (self.state.e_m, self.state.n_m), alt,
                         abs(rad) if radius_m is None else radius_m, cw)

    def _loiter_here(self) -> None:
        self.loiter = self._circle_at((self.state.e_m, self.state.n_m), self.state.u_m)

    def _setup_rtl(self) -> None:
        p = self.params
        alt = p["RTL_ALTITUDE"] if p["RTL_ALTITUDE"] >= 0 else self.state.u_m
        self.loiter = self._circle_at((0.0, 0.0), alt)


def _dz(x: float) -> float:
    """norm_input_dz: inside the RC deadzone the stick reads zero."""
    return 0.0 if abs(x) * RC_HALF_RANGE < RC_DEADZONE else x
