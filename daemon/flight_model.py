"""Kinematic fixed-wing flight model and L1-style guidance, in the local ENU frame around Home.

The aircraft turns at heading rate k·g·tan(bank)/V, k = turn_efficiency(airspeed) as measured on ArduPlane SITL's
plane (a coordinated turn has k = 1), so a steady bank gives the turn radius r = V²/(k·g·tan(bank)).
Bank follows its demand with a rate limit and a short lag, climb rate and airspeed follow theirs
within the TECS climb/sink and airspeed limits (the bank also within stall prevention's, when the limits
ask for it), and wind adds to the air-relative velocity. Pure arithmetic: deterministic for a given seed.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from pathguard.aircraft import stall_bank_limit_deg, turn_efficiency

G_M_S2 = 9.80665
ROLL_RATE_MAX_RAD_S = math.radians(90.0)
ROLL_TAU_S = 0.25
CLIMB_TAU_S = 0.8
AIRSPEED_ACCEL_M_S2 = 2.0
AIRSPEED_DECEL_M_S2 = 0.7  # level; SITL's plane: ~0.65 m/s^2 from 17 m/s after the takeoff's turn
TAKEOFF_ACCEL_M_S2 = 8.3  # SITL's plane at full throttle: 0 to 18 m/s in ~2 s on the ground
TAKEOFF_CLIMB_ACCEL_M_S2 = 3.0  # ... and 15 to 26 m/s in the ~4 s climb to 30 m
LANDED_DECEL_M_S2 = 3.0
# SITL's plane in NAV_TAKEOFF with TKOFF_OPTIONS bit 0, above TKOFF_LVL_ALT: TECS holds the climb and throttles
# back. Fitted to no_obstacle's climb-out (cruise 10 m/s) by distance past 10 m: 20.0, 18.0 and 14.8 m/s at 100,
# 150 and 200 m, against SITL's 21.7, 16.0 and 14.9
TECS_TAKEOFF_DECEL_M_S2 = 1.2
# SITL's air is this much warmer than ISA where its Home is (~640 m): its plane flies 1.062 times AIRSPEED_CRUISE
# over the ground with no wind (gs 10.62 at 10.0 m/s, three stretches of left_turn), ISA's thinning alone gives 1.031.
SITL_WARMER_K = 17.0
# What SITL's airframe climbs at, whatever TECS_CLMB_MAX asks: ~2.2 m/s at 10 m/s (GUIDED and AUTO climbs
# over the climb scenario's wall with TECS_CLMB_MAX 5, shedding ~1 m/s of airspeed), ~8 m/s at 27 m/s (the
# full-throttle takeoff climb); in between as a line through the two.
AIRFRAME_CLIMB = ((10.0, 2.2), (27.0, 8.0))
DEAD_ASTERN = 1e-9  # |sin| of the angle off astern within which a target counts as dead astern
SIN_45 = math.sqrt(0.5)  # AP_L1_Control: the capture angle's and the fly-back cone's limit
INDECISION_RAD = 0.9 * math.pi
NAV_TICK_S = 0.1  # ArduPlane's navigate task (L1, waypoint verify) runs at 10 Hz: one waypoint taken a tick


@dataclass
class AircraftState:
    e_m: float = 0.0
    n_m: float = 0.0
    u_m: float = 0.0  # altitude above Home
    heading_rad: float = 0.0  # air-relative course, clockwise from north
    roll_rad: float = 0.0
    climb_m_s: float = 0.0
    airspeed_m_s: float = 0.0
    on_ground: bool = True
    ve_m_s: float = 0.0  # ground velocity east
    vn_m_s: float = 0.0  # ground velocity north

    @property
    def pitch_rad(self) -> float:
        """Flight-path angle (the model has no angle of attack)."""
        if self.airspeed_m_s < 0.1:
            return 0.0
        return math.asin(max(-1.0, min(1.0, self.climb_m_s / self.airspeed_m_s)))

    @property
    def groundspeed_m_s(self) -> float:
        return math.hypot(self.ve_m_s, self.vn_m_s)


@dataclass(frozen=True)
class Limits:
    bank_rad: float
    climb_m_s: float
    sink_m_s: float
    airspeed_min_m_s: float
    airspeed_max_m_s: float
    stall_prevention: bool = False  # STALL_PREVENTION: the bank is capped by the airspeed (aircraft.py)


@dataclass(frozen=True)
class Demand:
    bank_rad: float = 0.0
    climb_m_s: float = 0.0
    airspeed_m_s: float = 10.0
    takeoff_roll: bool = False  # on the ground: accelerate and lift off at minimum airspeed (or liftoff_m_s)
    liftoff_m_s: float = 0.0
    full_throttle: bool = False  # the takeoff climb: airspeed rises at TAKEOFF_CLIMB_ACCEL_M_S2
    trading: bool = False  # TECS trades airspeed for height (TKOFF_OPTIONS' climb): sheds TECS_TAKEOFF_DECEL_M_S2


class Wind:
    """Steady wind plus optional seeded turbulence (a first-order Gauss-Markov process)."""

    def __init__(self, e_m_s: float = 0.0, n_m_s: float = 0.0, turbulence_m_s: float = 0.0,
                 seed: int = 0, tau_s: float = 5.0) -> None:
        self.mean = (e_m_s, n_m_s)
        self.sigma = turbulence_m_s
        self.tau_s = tau_s
        self._rng = random.Random(seed)
        self._gust = [0.0, 0.0]

    def step(self, dt: float) -> tuple[float, float]:
        if self.sigma > 0.0:
            a = math.exp(-dt / self.tau_s)
            b = self.sigma * math.sqrt(1.0 - a * a)
            self._gust = [a * g + b * self._rng.gauss(0.0, 1.0) for g in self._gust]
        return self.mean[0] + self._gust[0], self.mean[1] + self._gust[1]


def eas2tas(alt_amsl_m: float, warmer_k: float = 0.0) -> float:
    """True over equivalent airspeed in the ISA troposphere (``warmer_k`` above its temperature): ArduPlane holds
    equivalent airspeed (AIRSPEED_CRUISE), so at SITL's 640 m it flies ~3 % faster than that through the air
    (ISA), ~6 % in SITL's own air (SITL_WARMER_K)."""
    isa = 288.15 - 0.0065 * max(-500.0, min(alt_amsl_m, 11000.0))
    return math.sqrt((288.15 / isa) ** 5.2559 * (isa + warmer_k) / 288.15)


def step(state: AircraftState, demand: Demand, limits: Limits, wind_en: tuple[float, float],
         dt: float, tas_ratio: float = 1.0) -> None:
    """Advance ``state`` by ``dt`` seconds towards ``demand``; ``airspeed_m_s`` is equivalent airspeed, flown
    at ``tas_ratio`` times that through the air (``eas2tas``)."""
    if state.on_ground:
        _step_ground(state, demand, limits, dt)
        return
    bank_max = limits.bank_rad
    if limits.stall_prevention:
        bank_max = math.radians(stall_bank_limit_deg(state.airspeed_m_s, limits.airspeed_min_m_s,
                                                     math.degrees(bank_max)))
    bank_cmd = max(-bank_max, min(bank_max, demand.bank_rad))
    droll = (bank_cmd - state.roll_rad) * min(1.0, dt / ROLL_TAU_S)
    max_droll = ROLL_RATE_MAX_RAD_S * dt
    state.roll_rad += max(-max_droll, min(max_droll, droll))

    v_cmd = max(limits.airspeed_min_m_s, min(limits.airspeed_max_m_s, demand.airspeed_m_s))
    dv = v_cmd - state.airspeed_m_s
    accel = TAKEOFF_CLIMB_ACCEL_M_S2 if demand.full_throttle else AIRSPEED_ACCEL_M_S2
    decel = AIRSPEED_DECEL_M_S2 / math.cos(state.roll_rad) ** 2  # the induced drag of a bank: load factor squared
    if demand.trading:
        decel = max(decel, TECS_TAKEOFF_DECEL_M_S2)
    state.airspeed_m_s += max(-decel * dt, min(accel * dt, dv))

    climb_max = limits.climb_m_s
    if demand.climb_m_s > 0.0 and not demand.full_throttle:  # a level or sinking demand needs no airframe limit
        climb_max = min(climb_max, airframe_climb(state.airspeed_m_s))
    climb_cmd = max(-limits.sink_m_s, min(climb_max, demand.climb_m_s))
    state.climb_m_s += (climb_cmd - state.climb_m_s) * min(1.0, dt / CLIMB_TAU_S)

    v = max(state.airspeed_m_s, 0.1) * tas_ratio
    turn_rate = turn_efficiency(state.airspeed_m_s) * G_M_S2 * math.tan(state.roll_rad) / v
    state.heading_rad = (state.heading_rad + turn_rate * dt) % (2 * math.pi)
    v_h = math.sqrt(max(0.0, v * v - state.climb_m_s**2))
    state.ve_m_s = v_h * math.sin(state.heading_rad) + wind_en[0]
    state.vn_m_s = v_h * math.cos(state.heading_rad) + wind_en[1]
    state.e_m += state.ve_m_s * dt
    state.n_m += state.vn_m_s * dt
    state.u_m += state.climb_m_s * dt
    if state.u_m <= 0.0 and state.climb_m_s <= 0.0:
        # Touched down: the model has no crash, it just stops on the ground.
        state.u_m, state.climb_m_s, state.roll_rad, state.on_ground = 0.0, 0.0, 0.0, True


def airframe_climb(airspeed_m_s: float) -> float:
    """The climb rate SITL's airframe manages at this equivalent airspeed (AIRFRAME_CLIMB, at least 0.5 m/s)."""
    (v0, c0), (v1, c1) = AIRFRAME_CLIMB
    return max(0.5, c0 + (airspeed_m_s - v0) * (c1 - c0) / (v1 - v0))


def _step_ground(state: AircraftState, demand: Demand, limits: Limits, dt: float) -> None:
    state.roll_rad = state.climb_m_s = 0.0
    if demand.takeoff_roll:
        state.airspeed_m_s += TAKEOFF_ACCEL_M_S2 * dt
        if state.airspeed_m_s >= max(limits.airspeed_min_m_s, demand.liftoff_m_s):
            state.on_ground = False
            state.climb_m_s = min(limits.climb_m_s, demand.climb_m_s)
    else:
        state.airspeed_m_s = max(0.0, state.airspeed_m_s - LANDED_DECEL_M_S2 * dt)
    state.ve_m_s = state.airspeed_m_s * math.sin(state.heading_rad)
    state.vn_m_s = state.airspeed_m_s * math.cos(state.heading_rad)
    state.e_m += state.ve_m_s * dt
    state.n_m += state.vn_m_s * dt


# -- guidance -------------------------------------------------------------------------------

def l1_distance_m(groundspeed_m_s: float, period_s: float, damping: float) -> float:
    """AP_L1_Control's look-ahead: L1 = damping·period·V/π (minimum a few metres)."""
    return max(5.0, damping * period_s * max(groundspeed_m_s, 1.0) / math.pi)


def bank_to_carrot(state: AircraftState, carrot_en: tuple[float, float], l1_m: float, damping: float = 0.75) -> float:
    """Bank for AP_L1_Control's lateral acceleration a = 4ζ²·V²/L1·sin(η) that steers onto ``carrot``."""
    ve, vn = state.ve_m_s, state.vn_m_s
    v = math.hypot(ve, vn)
    if v < 0.5:
        ve, vn, v = math.sin(state.heading_rad), math.cos(state.heading_rad), 1.0
    de, dn = carrot_en[0] - state.e_m, carrot_en[1] - state.n_m
    d = math.hypot(de, dn)
    if d < 1e-6:
        return 0.0
    eta = max(-math.pi / 2, min(math.pi / 2, _angle_to(ve, vn, de / d, dn / d, v)))
    return math.atan(4.0 * damping * damping * v * v / l1_m * math.sin(eta) / G_M_S2)


def l1_waypoint_bank(state: AircraftState, a: tuple[float, float], b: tuple[float, float], l1_m: float,
                     damping: float = 0.75, last_nu: float = 0.0) -> tuple[float, float]:
    """AP_L1_Control::update_waypoint on the line a→b: the bank for a = 4ζ²·V²/L1·sin(Nu), and Nu (for
    the next call's ``last_nu``). Nu is the velocity's angle to the line plus the capture angle
    asin(crosstrack/L1), held to 45 degrees; farther than L1 behind a, inside 45 degrees of the line
    run back, it flies to a; more than 3 s of groundspeed past b, to b."""
    ve, vn = state.ve_m_s, state.vn_m_s
    v = math.hypot(ve, vn)
    if v < 0.1:
        ve, vn, v = 0.1 * math.sin(state.heading_rad), 0.1 * math.cos(state.heading_rad), 0.1
    pe, pn = state.e_m, state.n_m
    ue, un = b[0] - a[0], b[1] - a[1]
    length = math.hypot(ue, un)
    if length < 1e-6:  # no line: straight at b
        ue, un = b[0] - pe, b[1] - pn
        length = math.hypot(ue, un)
        if length < 1e-6:
            return 0.0, 0.0
    ue, un = ue / length, un / length
    ae, an = pe - a[0], pn - a[1]
    from_a = math.hypot(ae, an)
    along = ae * ue + an * un
    if from_a > l1_m and along / max(from_a, 1.0) < -SIN_45:
        nu = _angle_to(ve, vn, -ae / from_a, -an / from_a, v)
    elif along > length + 3.0 * v:
        be, bn = pe - b[0], pn - b[1]
        from_b = max(math.hypot(be, bn), 1e-9)
        nu = _angle_to(ve, vn, -be / from_b, -bn / from_b, v)
    else:
        crosstrack = an * ue - ae * un  # positive left of the line: a turn right closes it
        nu = _angle_to(ve, vn, ue, un, v) + math.asin(max(-SIN_45, min(SIN_45, crosstrack / max(l1_m, 0.1))))
    if abs(nu) > INDECISION_RAD and abs(last_nu) > INDECISION_RAD and nu * last_nu < 0.0:
        nu = last_nu  # AP_L1_Control::_prevent_indecision: the side chosen while turning away is kept
    accel = 4.0 * damping * damping * v * v / l1_m * math.sin(max(-math.pi / 2, min(math.pi / 2, nu)))
    return math.atan(accel / G_M_S2), nu


def _angle_to(ve: float, vn: float, ue: float, un: float, v: float) -> float:
    """Signed angle from the velocity (ve, vn) to the unit direction (ue, un), positive clockwise (turn
    right). Dead astern, as the turn back over Home after a straight takeoff is, rounding would pick
    the side: right, as AP_L1_Control's atan2(+0, -1) does and as SITL's plane turned in 9 of 12 such flights."""
    cross, dot = ve * un - vn * ue, ve * ue + vn * un
    if dot < 0.0 and abs(cross) <= DEAD_ASTERN * v:
        return math.pi
    return -math.atan2(cross, dot)


def l1_loiter_bank(state: AircraftState, center: tuple[float, float], radius_m: float, clockwise: bool,
                   l1_m: float, period_s: float, damping: float = 0.75, last_nu: float = 0.0) -> tuple[float, float]:
    """AP_L1_Control::update_loiter round ``center``: the bank, and Nu (for the next call's ``last_nu``).

    Outside the circle it captures the centre with the L1 law 4ζ²·V²/L1·sin(Nu); on the circle it flies
    the centripetal V²/R plus a PD correction of the radial error, switching where the two demands cross.
    A circle tighter than L1 is so flown at the bank it needs (up to the limit), not at L1's gentler turn."""
    vn, ve = state.vn_m_s, state.ve_m_s
    gs = max(math.hypot(ve, vn), 1.0)
    an, ae = state.n_m - center[1], state.e_m - center[0]
    d = math.hypot(an, ae)
    if d > 0.1:
        un, ue = an / d, ae / d
    elif math.hypot(ve, vn) >= 0.1:
        un, ue = vn / math.hypot(ve, vn), ve / math.hypot(ve, vn)
    else:
        un, ue = math.cos(state.heading_rad), math.sin(state.heading_rad)
    xtrack_vel_cap = un * ve - ue * vn  # across the radial (Vector2f % in north-east axes)
    ltrack_vel_cap = -(vn * un + ve * ue)  # along the radial, inbound
    nu = math.atan2(xtrack_vel_cap, ltrack_vel_cap)
    if abs(nu) > INDECISION_RAD and abs(last_nu) > INDECISION_RAD and nu * last_nu < 0.0:
        nu = last_nu
    acc_cap = 4.0 * damping * damping * gs * gs / l1_m * math.sin(max(-math.pi / 2, min(math.pi / 2, nu)))
    omega = 2.0 * math.pi / period_s
    err = d - radius_m
    pd = err * omega * omega + (-ltrack_vel_cap) * 2.0 * damping * omega
    direction = 1.0 if clockwise else -1.0
    vel_tangent = xtrack_vel_cap * direction
    if ltrack_vel_cap < 0.0 and vel_tangent < 0.0:  # flying the wrong way round: no PD turning it further so
        pd = max(pd, 0.0)
    acc_circ = direction * (pd + vel_tangent * vel_tangent / max(0.5 * radius_m, radius_m + err))
    accel = acc_cap if err > 0.0 and direction * acc_cap < direction * acc_circ else acc_circ
    return math.atan(accel / G_M_S2), nu


def leg_start(pos: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    """Where the leg to b is tracked from (Plane::set_next_WP): a, unless the aircraft is already past b's
    finish line, as a sharp corner's overshoot leaves it: then where it is (else b would be taken at once)."""
    return pos if passed_finish_line(pos, a, b) else a


def passed_finish_line(pos: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Location::past_interval_finish_line: past the line through b perpendicular to a→b."""
    ab = (b[0] - a[0], b[1] - a[1])
    if math.hypot(*ab) < 1e-6:
        return False
    return (pos[0] - b[0]) * ab[0] + (pos[1] - b[1]) * ab[1] >= 0.0
