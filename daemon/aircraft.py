"""The aircraft's turning physics: what a turn needs to clear an obstacle, sized from speed and bank.

Pure functions, shared by sensing (when is a direction blocked), decision (how fast may we fly
for this sensor) and checks (``pathguard check-config``). ArduPlane turns at up to its bank limit
(ROLL_LIMIT_DEG) on a radius v^2 / (g tan bank), and no tighter than its L1 guidance asks: flying
to a point (AUTO's legs, GUIDED's reposition, so every avoidance turn), AP_L1_Control demands at
most 4 zeta^2 v^2 / L1 with L1 = zeta T v / pi (NAVL1_DAMPING zeta, NAVL1_PERIOD T), a circle of
T v / (4 pi zeta): 35 m at 22 m/s with SITL's T = 15 s where the 65-degree bank limit would give
23 m (seen on SITL: its tightest turns at 22 m/s, p5/p10 30/37 m). Before the turn bites the
aircraft flies on for the reaction time (sensing, the command on the wire) and the roll-in (bank
limit / roll rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G_M_S2 = 9.80665
REACTION_S = 0.2  # reading -> debounced bit -> command acknowledged, with room
ROLL_RATE_DEG_S = 60.0  # ArduPlane's roll-in at its default roll controller tuning, conservative
ASSUMED_OBSTACLE_RADIUS_M = 10.0  # a single return says nothing of the obstacle's size: a mast-to-tower guess


@dataclass(frozen=True)
class Aircraft:
    """What the avoidance needs to know of the aircraft (read from the autopilot at start-up)."""

    bank_limit_deg: float = 45.0
    airspeed_cruise_m_s: float = 10.0
    airspeed_min_m_s: float = 7.0
    airspeed_max_m_s: float = 16.0
    navl1_period_s: float = 17.0  # NAVL1_PERIOD and NAVL1_DAMPING: how tightly AUTO tracks its legs
    navl1_damping: float = 0.75

    def turn_radius_m(self, speed_m_s: float) -> float:
        """The tightest turn it flies to a point (``flown_turn_radius_m``)."""
        return flown_turn_radius_m(speed_m_s, self.bank_limit_deg, self.navl1_period_s, self.navl1_damping)

    def avoid_distance_m(self, speed_m_s: float, clearance_m: float,
                         obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M) -> float:
        return avoid_distance_m(speed_m_s, self.bank_limit_deg, clearance_m, obstacle_radius_m,
                                radius_m=self.turn_radius_m(speed_m_s))

    def max_speed_for_range(self, range_m: float, clearance_m: float,
                            obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M) -> float:
        return _fastest(range_m, lambda v: self.avoid_distance_m(v, clearance_m, obstacle_radius_m))


def turn_radius_m(speed_m_s: float, bank_deg: float) -> float:
    """Radius of a coordinated level turn at ``speed_m_s`` and ``bank_deg``."""
    return speed_m_s * speed_m_s / (G_M_S2 * math.tan(math.radians(bank_deg)))


def l1_turn_radius_m(speed_m_s: float, period_s: float, damping: float) -> float:
    """The circle AP_L1_Control's largest demand (Nu = 90 deg) flies: T v / (4 pi zeta)."""
    return period_s * speed_m_s / (4.0 * math.pi * damping)


def flown_turn_radius_m(speed_m_s: float, bank_deg: float, period_s: float, damping: float) -> float:
    """The tightest turn ArduPlane flies to a point: the bank limit's, or the L1 guidance's when wider."""
    return max(turn_radius_m(speed_m_s, bank_deg), l1_turn_radius_m(speed_m_s, period_s, damping))


def reaction_distance_m(speed_m_s: float, bank_deg: float) -> float:
    """Distance flown straight on before the turn bites: reaction time plus roll-in."""
    return speed_m_s * (REACTION_S + bank_deg / ROLL_RATE_DEG_S)


def avoid_distance_m(speed_m_s: float, bank_deg: float, clearance_m: float,
                     obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M, *, radius_m: float | None = None) -> float:
    """How far ahead an obstacle's near face must be seen for a turn to pass it by ``clearance_m``.

    Straight on for the reaction distance d, then a circle of radius R: its centre is R to the side,
    the obstacle's centre D + r ahead, and the circle passes it by |centre - obstacle| - R, so
    D >= d - r + sqrt((r + c + R)^2 - R^2). ``radius_m``: R when not the bank limit's (``Aircraft``).
    """
    if speed_m_s <= 0:
        return 0.0
    radius = turn_radius_m(speed_m_s, bank_deg) if radius_m is None else radius_m
    r = obstacle_radius_m
    return reaction_distance_m(speed_m_s, bank_deg) - r + math.sqrt((r + clearance_m + radius) ** 2 - radius ** 2)


def max_speed_for_range(range_m: float, bank_deg: float, clearance_m: float,
                        obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M) -> float:
    """The highest speed at which an obstacle first seen at ``range_m`` can still be turned away from."""
    return _fastest(range_m, lambda v: avoid_distance_m(v, bank_deg, clearance_m, obstacle_radius_m))


def _fastest(range_m: float, distance_at) -> float:
    if distance_at(0.1) > range_m:
        return 0.0
    lo, hi = 0.1, 200.0
    for _ in range(60):  # the distance a turn needs grows with speed: bisect
        mid = 0.5 * (lo + hi)
        if distance_at(mid) <= range_m:
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class SpeedPlan:
    """The speed a sensor lets this aircraft fly: ``target_m_s`` None when cruise is already safe."""

    aircraft: Aircraft
    range_m: float
    clearance_m: float
    allowed_m_s: float  # the fastest at which an obstacle first seen at range_m can be turned from
    target_m_s: float | None  # airspeed to fly instead of cruise (never below the aircraft's minimum)

    @property
    def cruise_m_s(self) -> float:
        return self.aircraft.airspeed_cruise_m_s

    @property
    def bank_deg(self) -> float:
        return self.aircraft.bank_limit_deg

    @property
    def protected(self) -> bool:
        """Can the target (or cruise) speed be protected by the sensor at all?"""
        return (self.target_m_s or self.cruise_m_s) <= self.allowed_m_s + 1e-6

    def describe(self) -> str:
        a = self.aircraft
        need = a.avoid_distance_m(self.cruise_m_s, self.clearance_m)
        head = (f"at {self.cruise_m_s:g} m/s with {self.bank_deg:g} deg bank and NAVL1_PERIOD {a.navl1_period_s:g} s "
                f"(turns of {a.turn_radius_m(self.cruise_m_s):.0f} m) a head-on obstacle needs {need:.0f} m "
                f"to pass by {self.clearance_m:g} m; the sensor gives {self.range_m:g} m")
        if self.target_m_s is None:
            return f"{head}: cruise is safe"
        if not self.protected:
            return (f"{head}: even the aircraft's minimum {self.target_m_s:g} m/s needs "
                    f"{a.avoid_distance_m(self.target_m_s, self.clearance_m):.0f} m; flying at it")
        return f"{head}: flying at {self.target_m_s:.1f} m/s"


def speed_plan(aircraft: Aircraft, range_m: float, clearance_m: float) -> SpeedPlan:
    """How fast to fly so the sensor's range is enough to turn away from what it sees."""
    allowed = aircraft.max_speed_for_range(range_m, clearance_m)
    target = None
    if aircraft.airspeed_cruise_m_s > allowed:
        target = max(aircraft.airspeed_min_m_s, math.floor(allowed * 10.0) / 10.0)  # 0.1 m/s, rounded down
    return SpeedPlan(aircraft, range_m, clearance_m, allowed, target)
