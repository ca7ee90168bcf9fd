"""The aircraft's turning physics: what a turn needs to clear an obstacle, sized from speed and bank.

Pure functions, shared by sensing (when is a direction blocked), decision (how fast may we fly
for this sensor) and checks (``pathguard check-config``). ArduPlane turns at up to its bank limit
(ROLL_LIMIT_DEG) on a radius v^2 / (g tan bank), and no tighter than its L1 guidance asks: flying
to a point (AUTO's legs, GUIDED's reposition, so every avoidance turn), AP_L1_Control demands at
most 4 zeta^2 v^2 / L1 with L1 = zeta T v / pi (NAVL1_DAMPING zeta, NAVL1_PERIOD T), a circle of
T v / (4 pi zeta): 35 m at 22 m/s with SITL's T = 15 s where the 65-degree bank limit would give
23 m (seen on SITL: its tightest turns at 22 m/s, p5/p10 30/37 m). Before the turn bites the
aircraft flies on for the reaction time (sensing, the command on the wire) and the roll-in (bank
limit / roll rate). ArduPlane's stall prevention (STALL_PREVENTION, on by default) caps the bank by the
airspeed: at AIRSPEED_MIN it allows 25 degrees (seen on SITL's plane at 10 m/s: 25 degrees where L1 asked
for 33, a 90-degree turn 43 m long), so the slowest speed is not the tightest turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G_M_S2 = 9.80665
REACTION_S = 0.2  # reading -> debounced bit -> command acknowledged, with room
ROLL_RATE_DEG_S = 60.0  # ArduPlane's roll-in at its default roll controller tuning, conservative
ASSUMED_OBSTACLE_RADIUS_M = 10.0  # a single return says nothing of the obstacle's size: a mast-to-tower guess
STALL_BANK_FLOOR_DEG = 25.0  # the bank ArduPlane's stall prevention always allows (Plane::update_load_factor)
SPEED_STEP_M_S = 0.05  # the grid the speed of the shortest turn is found on
SCAN_STEP_M_S = 1.0  # the coarse scan for the fastest speed a range allows, refined by bisection
# Of the coordinated turn rate g tan(bank) / V that the bank gives: SITL's plane turns at ~0.74 of it up to
# its 22 m/s cruise (measured over its banked samples at 8-24 m/s), so the L1 loop banks harder for the same
# circle; faster, as it leaves a full-throttle takeoff at 28-30 m/s, at ~0.5 (0.50-0.58 at 24-34 m/s in
# no_obstacle flown at 10 and at 22 m/s): the turn back over Home runs that much wider before it tightens.
TURN_EFFICIENCY = 0.74
TURN_EFFICIENCY_FAST = 0.5
FAST_FROM_M_S, FAST_AT_M_S = 22.0, 30.0  # equivalent airspeed: TURN_EFFICIENCY up to the one, _FAST from the other


@dataclass(frozen=True)
class Aircraft:
    """What the avoidance needs to know of the aircraft (read from the autopilot at start-up)."""

    bank_limit_deg: float = 45.0
    airspeed_cruise_m_s: float = 10.0
    airspeed_min_m_s: float = 7.0
    airspeed_max_m_s: float = 16.0
    navl1_period_s: float = 17.0  # NAVL1_PERIOD and NAVL1_DAMPING: how tightly AUTO tracks its legs
    navl1_damping: float = 0.75
    stall_prevention: bool = True  # STALL_PREVENTION: the bank is capped by the airspeed

    def bank_deg(self, speed_m_s: float) -> float:
        """The bank it may fly at ``speed_m_s``: the bank limit, or less near AIRSPEED_MIN (stall prevention)."""
        if not self.stall_prevention:
            return self.bank_limit_deg
        return stall_bank_limit_deg(speed_m_s, self.airspeed_min_m_s, self.bank_limit_deg)

    def turn_radius_m(self, speed_m_s: float) -> float:
        """The tightest turn it is asked to fly to a point (``flown_turn_radius_m``): the reflex's circle."""
        return flown_turn_radius_m(speed_m_s, self.bank_deg(speed_m_s), self.navl1_period_s, self.navl1_damping)

    def circle_m(self, speed_m_s: float, tas_ratio: float = 1.0) -> float:
        """The circle it settles on turning as hard as it is asked at airspeed ``speed_m_s`` (``tas_ratio`` times
        that through the air): GUIDED's loiter round the circle of ``turn_radius_m``, flown by
        ``AP_L1_Control::update_loiter``, which asks v^2 / (r + e) for the circle it is on (radius r + e) plus
        Kx e, Kx = (2 pi / NAVL1_PERIOD)^2. An airframe that turns at k of the coordinated rate needs
        v^2 / (k (r + e)) to hold a circle, so it drifts out until Kx e makes up the rest: (r + e) e Kx =
        v^2 (1 / k - 1); never tighter than the bank it may fly gives. Flown on SITL's plane (asked 17.7, 22.1,
        25.4 and 28.6 m at 11.1, 14, 16 and 18 m/s): 27.2, 35.3, 40.1 and 45.1 m."""
        v = speed_m_s * tas_ratio
        r = self.turn_radius_m(speed_m_s)
        k = turn_efficiency(speed_m_s)
        kx = (2.0 * math.pi / max(self.navl1_period_s, 1e-3)) ** 2
        settled = 0.5 * (r + math.sqrt(r * r + 4.0 * v * v * (1.0 / k - 1.0) / kx))
        bank = math.radians(self.bank_deg(speed_m_s))
        banked = v * v / (k * G_M_S2 * math.tan(bank)) if bank > 0 else math.inf
        return max(settled, banked)

    def avoid_distance_m(self, speed_m_s: float, clearance_m: float,
                         obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M) -> float:
        """Sized on the circle asked: an obstacle of a few metres is passed some 50 degrees into the turn, before
        it has drifted out to ``circle_m`` (SITL's plane at 11 m/s passes a tower seen 38 m ahead by 14.1 m, this
        says 14.8; on the settled circle it would say 9.9)."""
        return avoid_distance_m(speed_m_s, self.bank_deg(speed_m_s), clearance_m, obstacle_radius_m,
                                radius_m=self.turn_radius_m(speed_m_s))

    def wall_distance_m(self, speed_m_s: float, clearance_m: float, tas_ratio: float = 1.0) -> float:
        """Sized on the circle settled on: a face met square on is passed a quarter turn in, which SITL's plane at
        11.1 m/s flies 34-35 m on from the command (27.2 m circle), where the circle asked would say 27 m."""
        return wall_distance_m(speed_m_s * tas_ratio, self.bank_deg(speed_m_s), clearance_m,
                               radius_m=self.circle_m(speed_m_s, tas_ratio))

    def max_speed_for_range(self, range_m: float, clearance_m: float,
                            obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M) -> float:
        return _fastest(range_m, lambda v: self.avoid_distance_m(v, clearance_m, obstacle_radius_m))

    def tightest_speed_m_s(self, clearance_m: float, obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M) -> float:
        """The airspeed in [AIRSPEED_MIN, AIRSPEED_CRUISE] whose turn needs the least distance: slower than it,
        stall prevention takes more bank away than the speed gives back."""
        lo, hi = self.airspeed_min_m_s, max(self.airspeed_min_m_s, self.airspeed_cruise_m_s)
        grid = [lo + i * SPEED_STEP_M_S for i in range(int((hi - lo) / SPEED_STEP_M_S) + 1)]
        return min(grid, key=lambda v: (round(self.avoid_distance_m(v, clearance_m, obstacle_radius_m), 6), v))


def turn_efficiency(airspeed_m_s: float) -> float:
    """The fraction of the coordinated turn rate SITL's plane turns at, at this equivalent airspeed."""
    if airspeed_m_s <= FAST_FROM_M_S:
        return TURN_EFFICIENCY
    x = (airspeed_m_s - FAST_FROM_M_S) / (FAST_AT_M_S - FAST_FROM_M_S)
    return TURN_EFFICIENCY + (TURN_EFFICIENCY_FAST - TURN_EFFICIENCY) * max(0.0, min(1.0, x))


def stall_bank_limit_deg(airspeed_m_s: float, airspeed_min_m_s: float, bank_limit_deg: float) -> float:
    """ArduPlane's stall prevention: a bank's load factor 1/sqrt(cos bank) may not exceed airspeed / AIRSPEED_MIN,
    and 25 degrees is always allowed (``Plane::update_load_factor``)."""
    ratio = airspeed_m_s / max(airspeed_min_m_s, 1.0)
    if ratio <= 1.0:
        return min(bank_limit_deg, STALL_BANK_FLOOR_DEG)
    return min(bank_limit_deg, max(STALL_BANK_FLOOR_DEG, math.degrees(math.acos(1.0 / (ratio * ratio)))))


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


def wall_distance_m(speed_m_s: float, bank_deg: float, clearance_m: float, *, radius_m: float | None = None) -> float:
    """How far ahead a face met square on (a wall, a building wider than the turn) must be seen for a turn to
    pass along it by ``clearance_m``: the reaction distance, then a quarter circle of radius R until the
    aircraft flies along the face, d + R + c (``avoid_distance_m`` as the obstacle's radius grows without
    bound). ``radius_m``: R when not the bank limit's (``Aircraft``)."""
    if speed_m_s <= 0:
        return 0.0
    radius = turn_radius_m(speed_m_s, bank_deg) if radius_m is None else radius_m
    return reaction_distance_m(speed_m_s, bank_deg) + radius + clearance_m


def max_speed_for_range(range_m: float, bank_deg: float, clearance_m: float,
                        obstacle_radius_m: float = ASSUMED_OBSTACLE_RADIUS_M) -> float:
    """The highest speed at which an obstacle first seen at ``range_m`` can still be turned away from."""
    return _fastest(range_m, lambda v: avoid_distance_m(v, bank_deg, clearance_m, obstacle_radius_m))


def _fastest(range_m: float, distance_at) -> float:
    """The highest speed whose distance fits ``range_m`` (0 if none). The distance grows with speed but for
    stall prevention's dip near AIRSPEED_MIN, so a coarse scan finds the last fit and a bisection refines it."""
    fits = [v for v in (0.1 + SCAN_STEP_M_S * i for i in range(200)) if distance_at(v) <= range_m]
    if not fits:
        return 0.0
    lo, hi = fits[-1], fits[-1] + SCAN_STEP_M_S
    for _ in range(40):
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
    tightest_m_s: float = 0.0  # the airspeed of the shortest turn: no limit goes below it
    tas_ratio: float = 1.0  # true over equivalent airspeed where it flies: its turns are flown at the true airspeed

    @property
    def cruise_m_s(self) -> float:
        return self.aircraft.airspeed_cruise_m_s

    @property
    def flown_m_s(self) -> float:
        """The airspeed the plan flies: its target, or cruise."""
        return self.target_m_s if self.target_m_s is not None else self.cruise_m_s

    @property
    def floor_m_s(self) -> float:
        """The slowest a limit may go (0.1 m/s steps): the shortest turn's speed, at least AIRSPEED_MIN, at most
        the plan's own speed."""
        return max(self.aircraft.airspeed_min_m_s,
                   min(self.flown_m_s, math.ceil(self.tightest_m_s * 10.0 - 1e-6) / 10.0))

    @property
    def bank_deg(self) -> float:
        return self.aircraft.bank_limit_deg

    @property
    def protected(self) -> bool:
        """Can the target (or cruise) speed be protected by the sensor at all?"""
        return self.flown_m_s <= self.allowed_m_s + 1e-6

    @property
    def wall_needs_m(self) -> float:
        """How far ahead a face met square on must be seen at the flown speed (a wall is not what the plan's
        speed is sized for: one return says nothing of its width)."""
        return self.aircraft.wall_distance_m(self.flown_m_s, self.clearance_m, self.tas_ratio)

    @property
    def wall_clearance_m(self) -> float:
        """How far from such a face, seen at the sensor's range, a turn at the flown speed stays."""
        return self.clearance_m + self.range_m - self.wall_needs_m

    def summary(self) -> dict[str, object]:
        """The plan as the ``speed_plan`` event and ``check-config --json`` give it."""
        return {"text": self.describe(), "allowed_m_s": round(self.allowed_m_s, 1), "target_m_s": self.target_m_s,
                "protected": self.protected, "wall_needs_m": round(self.wall_needs_m, 1),
                "wall_clearance_m": round(self.wall_clearance_m, 1)}

    def describe(self) -> str:
        a = self.aircraft
        need = a.avoid_distance_m(self.cruise_m_s, self.clearance_m)
        head = (f"at {self.cruise_m_s:g} m/s with {self.bank_deg:g} deg bank and NAVL1_PERIOD {a.navl1_period_s:g} s "
                f"(turns of {a.turn_radius_m(self.cruise_m_s):.0f} m) a head-on obstacle needs {need:.0f} m "
                f"to pass by {self.clearance_m:g} m; the sensor gives {self.range_m:g} m")
        if self.target_m_s is None:
            speed = "cruise is safe"
        elif not self.protected:
            v = self.target_m_s  # slower than the speed of the shortest turn, stall prevention takes bank away
            slowest = f"the aircraft's minimum {v:g} m/s" if v <= a.airspeed_min_m_s + 1e-6 else \
                f"{v:g} m/s, the speed of its shortest turn,"
            speed = f"even {slowest} needs {a.avoid_distance_m(v, self.clearance_m):.0f} m; flying at it"
        else:
            speed = f"flying at {self.target_m_s:.1f} m/s"
        wall = f"a wall met square on needs {self.wall_needs_m:.0f} m at {self.flown_m_s:g} m/s"
        if self.wall_clearance_m < self.clearance_m:
            wall += f": passed by {max(0.0, self.wall_clearance_m):.0f} m"
        return f"{head}: {speed}; {wall}"


def speed_plan(aircraft: Aircraft, range_m: float, clearance_m: float, tas_ratio: float = 1.0) -> SpeedPlan:
    """How fast to fly so the sensor's range is enough to turn away from what it sees. The speed is sized on the
    head-on formula at the airspeed, as it was checked on SITL's towers (14.1 m flown where it says 14.8); what a
    wall would leave (``wall_needs_m``) on the circle flown ``tas_ratio`` times faster through the air
    (``flight_model.eas2tas`` where it flies)."""
    allowed = aircraft.max_speed_for_range(range_m, clearance_m)
    tightest = aircraft.tightest_speed_m_s(clearance_m)
    target = None
    if aircraft.airspeed_cruise_m_s > allowed:
        # 0.1 m/s, rounded down; where no speed from AIRSPEED_MIN up is protected, the one whose turn is shortest
        fits = allowed >= aircraft.airspeed_min_m_s
        target = max(aircraft.airspeed_min_m_s, math.floor((allowed if fits else tightest) * 10.0) / 10.0)
    return SpeedPlan(aircraft, range_m, clearance_m, allowed, target, tightest, tas_ratio)
