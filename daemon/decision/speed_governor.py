"""Never outrun the sensor: fly at the airspeed whose turn the sensor's range can still give.

ArduCopter's AC_Avoid limits speed by the distance to obstacles; a wing cannot stop, so pathguard
limits it by the distance the LIDAR sees. The limit is DO_CHANGE_SPEED (accepted in AUTO and GUIDED
only, inside [AIRSPEED_MIN, AIRSPEED_MAX]); ArduPlane forgets it on every mode change (Mode::enter),
so it is sent again on each entry to AUTO or GUIDED, and cruise is restored (-2) when the flight ends.

NAV_TAKEOFF climbs at full throttle (SITL's plane leaves it at ~28 m/s, where no turn fits in a 40 m
sensor's range) unless TKOFF_OPTIONS bit 0 lets TECS hold the airspeed asked, above TKOFF_LVL_ALT and
with an airspeed sensor (``Plane::takeoff_calc_throttle``): ``hold_takeoff_airspeed`` sets it where the
config allows, so the climb-out is flown at the speed the sensor protects too.

The range bounds the speed over the ground toward what lies ahead, not the airspeed: with a tailwind
the aircraft closes on an obstacle at airspeed plus wind. The tailwind along the track (groundspeed
less airspeed, averaged over a few seconds of flight so a gust does not move the limit) is taken off
the speed the sensor allows; into wind the plan's own limit holds.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

from pathguard.aircraft import SpeedPlan, speed_plan
from pathguard.ardupilot import TKOFF_THROTTLE_RANGE
from pathguard.flight_model import eas2tas
from pathguard.link.errors import LinkError
from pathguard.link.state import PlaneMode, mode_name
from pathguard.logs import get_logger

log = get_logger("decision.speed")

GOVERNED_MODES = frozenset({PlaneMode.AUTO, PlaneMode.GUIDED})
RETRY_S = 1.0  # wall seconds between attempts when the autopilot refused
USABLE_RANGE = 0.95  # of the sensor's maximum range: the last metres go to debounce and noise
TAILWIND_TAU_S = 4.0  # flight seconds the tailwind estimate averages over: a gust passes, a new leg's wind shows
STEP_M_S = 0.5  # a tailwind moves the limit in these steps, so telemetry's noise does not resend it
# Less than this, or STILL_FRACTION of the true airspeed, is not told from still air: the air's temperature is
# not known (15 K off ISA is 2.6 % of true airspeed; SITL's air is 6 % over its equivalent airspeed, ISA's 3 %)
DEADBAND_M_S = 0.5
STILL_FRACTION = 0.05


class SpeedGovernor:
    """``plan`` is computed from the aircraft the autopilot reported; ``run()`` keeps it in force."""

    def __init__(self, vehicle: Any, cfg: Any, events: Any, speedup: float = 1.0) -> None:
        self.vehicle = vehicle
        self.events = events
        self.speedup = speedup  # flight seconds per wall second (a simulator run faster than real time)
        frame = getattr(vehicle, "frame", None)  # where it flies: its turns at the true airspeed there
        tas = eas2tas(frame.alt_m + cfg.mission.cruise_alt_m) if frame is not None else 1.0
        self.plan: SpeedPlan = speed_plan(vehicle.aircraft, cfg.lidar.max_range_m * USABLE_RANGE,
                                          cfg.avoidance.safety_radius_m, tas)
        self.tailwind_m_s = 0.0
        self._along_m_s = 0.0  # groundspeed less true airspeed, averaged: the tailwind while no wind is known
        self.wind_en: tuple[float, float] | None = None  # the wind, averaged over level flight (m/s east, north)
        self.still_air_m_s = DEADBAND_M_S  # a tailwind estimate below this is still air (grows with the airspeed)
        self.limit_m_s: float | None = None  # in force since the mode was entered (None: cruise)
        self._applied_mode: int | None = None  # the mode in which the limit was last accepted
        self._seen_t: float | None = None

    async def hold_takeoff_airspeed(self, allowed: bool = True) -> None:
        """Before the mission: set TKOFF_OPTIONS bit 0 (``allowed``, with an airspeed sensor in use) so that the
        takeoff climb is flown at the airspeed asked, not at full throttle; told (``takeoff_throttle``) either
        way, with why where it stays at full throttle."""
        options, sensor = await asyncio.gather(self.vehicle.read_param("TKOFF_OPTIONS", 0.6),
                                               self.vehicle.read_param("ARSPD_USE", 0.6))
        set_now = False
        if options is None:
            why = "this firmware has no TKOFF_OPTIONS (ArduPlane 4.5+)"
        elif int(options) & TKOFF_THROTTLE_RANGE:
            why = None
        elif not sensor:
            why = "no airspeed sensor in use (ARSPD_USE 0): TKOFF_OPTIONS bit 0 needs one"
        elif not allowed:
            why = "[avoidance] takeoff_airspeed_hold is off"
        else:
            got = await self.vehicle.set_param("TKOFF_OPTIONS", float(int(options) | TKOFF_THROTTLE_RANGE))
            set_now = got is not None and bool(int(got) & TKOFF_THROTTLE_RANGE)
            why = None if set_now else "the autopilot did not take TKOFF_OPTIONS"
        tecs = why is None
        if tecs:
            by = ", set by pathguard" if set_now else ""
            text = f"the takeoff climb holds the airspeed asked (TKOFF_OPTIONS bit 0{by})"
        else:
            text = f"the takeoff climbs at full throttle, faster than the sensor protects until it slows: {why}"
            log.warning("takeoff_throttle", text=text)
        self.events.emit("takeoff_throttle", tecs=tecs, set_by_pathguard=set_now, text=text)

    def limit_for(self, tailwind_m_s: float) -> float | None:
        """The airspeed to fly with ``tailwind_m_s`` along the track: the plan's, or lower so that the
        groundspeed stays within what the sensor allows (in STEP_M_S steps, never below the speed of the
        shortest turn: slower, stall prevention takes bank away); None is cruise."""
        p = self.plan
        base = p.target_m_s if p.target_m_s is not None else p.cruise_m_s
        want = p.allowed_m_s - (tailwind_m_s if tailwind_m_s >= self.still_air_m_s else 0.0)
        if want < base:
            base = max(p.floor_m_s, min(base, math.floor(want / STEP_M_S) * STEP_M_S))
        return None if base >= p.cruise_m_s - 1e-6 else round(base, 1)

    def observe(self, s: Any) -> None:
        """Fold one telemetry snapshot into the wind estimate and tell the tailwind along the course now. The
        wind is the ground velocity less the air's along the nose (``VehicleState.wind_en``, level flight only),
        averaged; its component along the course is the tailwind, so a turn onto a downwind leg lowers the limit
        as the course comes round, not seconds later as a tailwind averaged along the track would (bench avoid
        seed 14: a low building met at 12.5 m/s over the ground just after such a turn, the limit still the
        upwind leg's cruise). Until a level snapshot tells the wind: groundspeed less true airspeed (ArduPlane
        reports the equivalent one, so it is scaled for the height flown, ISA), averaged."""
        if not (math.isfinite(s.groundspeed_m_s) and math.isfinite(s.airspeed_m_s)) \
                or s.airspeed_m_s < 0.5 * self.plan.aircraft.airspeed_min_m_s:
            return  # on the ground, or no airspeed: nothing to learn
        tas = s.true_airspeed_m_s()
        self.still_air_m_s = max(DEADBAND_M_S, STILL_FRACTION * tas)
        weight = 1.0 if self._seen_t is None else 1.0 - math.exp(
            -max(0.0, s.t_monotonic - self._seen_t) * self.speedup / TAILWIND_TAU_S)
        self._seen_t = s.t_monotonic
        self._along_m_s += weight * (s.groundspeed_m_s - tas - self._along_m_s)
        wind = s.wind_en(tas / s.airspeed_m_s)
        if wind is not None:
            was = self.wind_en or wind
            self.wind_en = (was[0] + weight * (wind[0] - was[0]), was[1] + weight * (wind[1] - was[1]))
        if self.wind_en is not None and math.isfinite(s.course_deg):
            course = math.radians(s.course_deg)
            self.tailwind_m_s = self.wind_en[0] * math.sin(course) + self.wind_en[1] * math.cos(course)
        else:
            self.tailwind_m_s = self._along_m_s

    def _changes(self, want: float | None) -> bool:
        """Is ``want`` worth sending over the limit in force? Lower at once (the tailwind grew); higher only
        by two steps or more, so a limit at a step's edge does not go back and forth with the gusts; back to
        the plan's own speed whenever no tailwind is told (a turn's course sweeping past downwind left 9.5 of
        a 10 m/s cruise in force on a leg flown into the wind)."""
        now = self.plan.cruise_m_s if self.limit_m_s is None else self.limit_m_s
        new = self.plan.cruise_m_s if want is None else want
        calm = self.tailwind_m_s < self.still_air_m_s  # ``want`` is then the plan's own speed (``limit_for``)
        return new < now - 1e-6 or new >= now + 2 * STEP_M_S - 1e-6 or (calm and abs(new - now) > 1e-6)

    async def run(self) -> None:
        async for s in self.vehicle.states():
            if not s.armed or s.custom_mode not in GOVERNED_MODES:
                self._applied_mode = None
                continue
            self.observe(s)
            want = self.limit_for(self.tailwind_m_s)
            entered = s.custom_mode != self._applied_mode
            if not entered and not self._changes(want):
                continue
            if entered and want is None:  # the mode's entry restored cruise already
                self._applied_mode, self.limit_m_s = s.custom_mode, None
                continue
            try:
                await self.vehicle.change_speed(want)
            except (LinkError, TimeoutError) as exc:
                log.warning("speed_limit_refused", error=str(exc), retry_s=RETRY_S)
                await asyncio.sleep(RETRY_S)
                continue
            self._applied_mode, self.limit_m_s = s.custom_mode, want
            self.events.emit("speed_limit", airspeed_m_s=want if want is not None else self.plan.cruise_m_s,
                             mode=mode_name(s.custom_mode), tailwind_m_s=round(self.tailwind_m_s, 1))

    async def restore(self) -> None:
        """Cruise again (the flight is over, or pathguard stops). Outside AUTO and GUIDED the mode change
        that took the aircraft there has restored it already (and DO_CHANGE_SPEED would be refused)."""
        if self.limit_m_s is None:
            return
        mode = self.vehicle.state.custom_mode
        by = "mode change"
        if mode in GOVERNED_MODES:
            try:
                await self.vehicle.change_speed(None)
            except (LinkError, TimeoutError) as exc:
                log.warning("speed_restore_failed", error=str(exc))
                return
            by = "DO_CHANGE_SPEED -2"
        self.events.emit("speed_restored", airspeed_m_s=self.plan.cruise_m_s, by=by, mode=mode_name(mode))
