"""The vehicle as last heard: one immutable snapshot, replaced whole on every update."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pathguard.ardupilot import PlaneMode
from pathguard.flight_model import eas2tas

NAN = float("nan")
WIND_LEVEL_DEG = 10.0  # banked further, the nose is no measure of the course through the air
WIND_MIN_AIRSPEED_M_S = 3.0  # below it (on the ground, a pitot not yet reading) no wind is told




def mode_name(custom_mode: int | None) -> str:
    if custom_mode is None:
        return "UNKNOWN"
    try:
        return PlaneMode(custom_mode).name
    except ValueError:
        return f"MODE_{custom_mode}"


@dataclass(frozen=True)
class Identity:
    """Who answered: from its HEARTBEAT and (if it answers) AUTOPILOT_VERSION."""

    system_id: int
    component_id: int
    autopilot: str  # "ardupilot", "px4", "generic", ...
    mav_autopilot: int
    vehicle: str  # "fixed_wing", "quadrotor", ...
    mav_type: int
    firmware: str  # "4.5.7" or "unknown"

    @property
    def is_arduplane(self) -> bool:
        return self.autopilot == "ardupilot" and self.vehicle == "fixed_wing"


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL


@dataclass(frozen=True)
class VehicleState:
    """Everything the decision layer reads about the aircraft, at one instant."""

    t_monotonic: float = 0.0
    lat_deg: float = NAN
    lon_deg: float = NAN
    alt_amsl_m: float = NAN
    alt_rel_m: float = NAN
    e_m: float = NAN  # local ENU around Home
    n_m: float = NAN
    u_m: float = NAN
    heading_deg: float = NAN
    groundspeed_m_s: float = NAN
    course_deg: float = NAN  # of the ground velocity, clockwise from north (off the heading by a crosswind's crab)
    airspeed_m_s: float = NAN
    throttle_pct: float = NAN  # VFR_HUD's throttle, 0..100
    roll_deg: float = NAN
    pitch_deg: float = NAN
    yaw_deg: float = NAN
    custom_mode: int | None = None
    armed: bool = False
    home: Home | None = None
    mission_current: int | None = None
    last_item_reached: int | None = None
    items_reached: int = 0  # count of MISSION_ITEM_REACHED received, to tell repeats of one seq apart
    link_ok: bool = False
    link_age_s: float = math.inf  # since the autopilot's last HEARTBEAT
    position_age_s: float = math.inf
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def mode(self) -> str:
        return mode_name(self.custom_mode)

    @property
    def position_valid(self) -> bool:
        """ArduPlane reports 0,0 until its EKF has a fix."""
        return (math.isfinite(self.lat_deg) and math.isfinite(self.lon_deg)
                and not (self.lat_deg == 0.0 and self.lon_deg == 0.0))

    @property
    def ready(self) -> bool:
        return self.position_valid and self.home is not None

    def true_airspeed_m_s(self) -> float:
        """The airspeed through the air: ArduPlane reports the equivalent one, scaled here for the height flown
        (ISA). NaN without an airspeed reading."""
        return self.airspeed_m_s * (eas2tas(self.alt_amsl_m) if math.isfinite(self.alt_amsl_m) else 1.0)

    def turn_speed_m_s(self) -> float:
        """The speed a turn away from what lies ahead is sized for: the faster of groundspeed and true airspeed
        (ISA at the height flown). A tailwind closes on the obstacle faster; a crosswind, a headwind or a gust
        slows the closing over the ground but not the turn, which is flown in the air. NaN without groundspeed."""
        if not math.isfinite(self.groundspeed_m_s):
            return math.nan
        if not math.isfinite(self.airspeed_m_s):
            return self.groundspeed_m_s
        return max(self.groundspeed_m_s, self.true_airspeed_m_s())

    def wind_en(self, tas_ratio: float = 1.0) -> tuple[float, float] | None:
        """The wind (m/s toward east, north) this snapshot implies: the ground velocity less the air's, the true
        airspeed (``tas_ratio`` times the equivalent one reported) along the nose. None without the readings or
        banked past WIND_LEVEL_DEG, where a turn's sideslip puts the nose off the course through the air."""
        readings = (self.groundspeed_m_s, self.course_deg, self.heading_deg, self.airspeed_m_s, self.roll_deg)
        if not all(math.isfinite(v) for v in readings) or abs(self.roll_deg) > WIND_LEVEL_DEG \
                or self.airspeed_m_s < WIND_MIN_AIRSPEED_M_S:
            return None
        course, nose = math.radians(self.course_deg), math.radians(self.heading_deg)
        tas = self.airspeed_m_s * tas_ratio
        return (self.groundspeed_m_s * math.sin(course) - tas * math.sin(nose),
                self.groundspeed_m_s * math.cos(course) - tas * math.cos(nose))
