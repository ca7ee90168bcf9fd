"""The ArduPlane parameters the simulator models, with ArduPlane's names, defaults and types.

Only parameters whose behaviour is simulated are listed; a PARAM_REQUEST_READ for any other name
is ignored, as ArduPilot ignores names it does not know. Names follow 4.6/4.7 (MAV_GCS_SYSID,
AIRSPEED_CRUISE); the older aliases are accepted on read and set.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    type: int  # MAV_PARAM_TYPE
    doc: str


_I8, _I16, _I32, _F = (mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16,
                       mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_REAL32)

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("MAV_SYSID", 1, _I16, "this vehicle's MAVLink system id"),
    ParamSpec("MAV_GCS_SYSID", 255, _I16, "GCS system id: RC overrides and GCS failsafe heartbeats"),
    ParamSpec("RC_OVERRIDE_TIME", 3.0, _F, "s an RC override lasts without a refresh (-1 forever)"),
    ParamSpec("RCMAP_ROLL", 1, _I8, "roll input channel"),
    ParamSpec("RCMAP_PITCH", 2, _I8, "pitch input channel"),
    ParamSpec("RCMAP_THROTTLE", 3, _I8, "throttle input channel"),
    ParamSpec("RCMAP_YAW", 4, _I8, "yaw input channel"),
    ParamSpec("STICK_MIXING", 1, _I8, "pilot sticks in AUTO/GUIDED: 0 none, 1 FBW mixing, 2 direct"),
    ParamSpec("WP_RADIUS", 15.0, _I16, "m, default waypoint acceptance radius"),
    ParamSpec("WP_LOITER_RAD", 40.0, _I16, "m, loiter radius (positive clockwise)"),
    ParamSpec("AIRSPEED_CRUISE", 10.0, _F, "m/s, target airspeed in auto modes"),
    ParamSpec("AIRSPEED_MIN", 7.0, _I16, "m/s, minimum airspeed"),
    ParamSpec("AIRSPEED_MAX", 16.0, _I16, "m/s, maximum airspeed"),
    ParamSpec("ROLL_LIMIT_DEG", 45.0, _F, "deg, bank limit"),
    ParamSpec("STALL_PREVENTION", 1, _I8, "bank capped by airspeed near AIRSPEED_MIN (25 deg at it)"),
    ParamSpec("PTCH_LIM_MAX_DEG", 20.0, _F, "deg, pitch-up limit"),
    ParamSpec("PTCH_LIM_MIN_DEG", -25.0, _F, "deg, pitch-down limit"),
    ParamSpec("TECS_CLMB_MAX", 3.0, _F, "m/s, maximum climb rate"),
    ParamSpec("TECS_SINK_MAX", 4.0, _F, "m/s, maximum sink rate"),
    ParamSpec("NAVL1_PERIOD", 17.0, _F, "s, L1 navigation period"),
    ParamSpec("NAVL1_DAMPING", 0.75, _F, "L1 damping ratio"),
    ParamSpec("RTL_ALTITUDE", 100.0, _F, "m above Home for RTL (-1: keep current altitude)"),
    ParamSpec("FS_GCS_ENABL", 0, _I8, "GCS failsafe: 0 off, 1 on"),
    ParamSpec("FS_LONG_TIMEOUT", 5.0, _F, "s without GCS heartbeat before the long failsafe"),
    ParamSpec("FS_LONG_ACTN", 1, _I8, "long failsafe action: 0 continue (AUTO), 1 RTL, 2 glide"),
    ParamSpec("THROTTLE_NUDGE", 1, _I8, "throttle stick above half raises airspeed in auto modes"),
    ParamSpec("ARSPD_USE", 1, _I8, "airspeed sensor used for flight control"),
    ParamSpec("TKOFF_OPTIONS", 0, _I16, "bit 0: TECS holds the airspeed in the takeoff climb (airspeed sensor "
                                          "needed) instead of full throttle"),
    ParamSpec("TKOFF_LVL_ALT", 10.0, _F, "m, below it the takeoff climbs level-winged at full throttle"),
)

ALIASES = {
    "SYSID_THISMAV": "MAV_SYSID",
    "SYSID_MYGCS": "MAV_GCS_SYSID",
    "TRIM_ARSPD_CM": "AIRSPEED_CRUISE",
    "ARSPD_FBW_MIN": "AIRSPEED_MIN",
    "ARSPD_FBW_MAX": "AIRSPEED_MAX",
}
_CM_ALIASES = {"TRIM_ARSPD_CM"}


class Params:
    """Parameter values by name, in the order ArduPilot would index them."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._specs = {s.name: s for s in SPECS}
        self.values: dict[str, float] = {s.name: float(s.default) for s in SPECS}
        for name, value in (overrides or {}).items():
            self.set(name, value)

    @property
    def names(self) -> list[str]:
        return list(self._specs)

    def canonical(self, name: str) -> str | None:
        name = ALIASES.get(name, name)
        return name if name in self._specs else None

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def get(self, name: str) -> float | None:
        canon = self.canonical(name)
        if canon is None:
            return None
        value = self.values[canon]
        return value * 100.0 if name in _CM_ALIASES else value

    def set(self, name: str, value: float) -> bool:
        canon = self.canonical(name)
        if canon is None:
            return False
        value = float(value) / (100.0 if name in _CM_ALIASES else 1.0)
        if self._specs[canon].type != _F:
            value = float(round(value))
        self.values[canon] = value
        return True

    def type_of(self, name: str) -> int:
        return self._specs[self.canonical(name) or name].type

    def index_of(self, name: str) -> int:
        return self.names.index(self.canonical(name) or name)
