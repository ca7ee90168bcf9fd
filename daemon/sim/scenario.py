"""Simulator scenarios: one TOML file with Home, the target points (or a mission file), the
obstacles, the vehicle, the LIDAR, the wind and a list of faults to inject.

Validated like the configuration (``pathguard.schema``): unknown keys, wrong types and bad
values are ``ScenarioError`` naming the file and the key path (``obstacle[2].radius_m``).
Positions are ENU metres from Home (``e_m``, ``n_m``) or geodetic (``lat_deg``, ``lon_deg``);
altitudes are metres above Home. See ``config/scenarios/figure6.toml`` for a commented example.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

from pathguard import schema
from pathguard.ardupilot import PlaneMode as _PlaneMode
from pathguard.errors import ScenarioError
from pathguard.flight_model import Wind
from pathguard.geodesy import LocalFrame
from pathguard.schema import meta
from pathguard.sim.world import Box, Cylinder, Obstacle, Sphere, World

SCENARIO_DIR = Path(__file__).resolve().parent.parent.parent / "config" / "scenarios"

FaultKind = Literal["link_drop", "lidar_stale", "lidar_disconnect", "lidar_garbage", "lidar_spike", "worker_kill",
                    "worker_hang", "worker_slow", "upload_reject", "autopilot_reboot", "mode_override"]
Trigger = Literal["takeoff", "first_detection", "first_reroute", "first_replan", "first_upload", "mission_start"]
PlaneMode = Literal["MANUAL", "CIRCLE", "STABILIZE", "FBWA", "FBWB", "CRUISE", "AUTO", "RTL", "LOITER", "GUIDED"]
MODE_NUMBERS = {m.name: m.value for m in _PlaneMode}
NEEDS_DURATION = {"link_drop", "lidar_stale", "lidar_disconnect", "lidar_garbage", "worker_hang",
                  "worker_slow"}


@dataclass(frozen=True)
class HomeSpec:
    lat_deg: float = field(default=-35.363261, metadata=meta("Home latitude", min=-90.0, max=90.0))
    lon_deg: float = field(default=149.165230, metadata=meta("Home longitude", min=-180.0, max=180.0))
    alt_amsl_m: float = field(default=584.0, metadata=meta("Home altitude above mean sea level", min=-500.0,
                                                           max=9000.0))
    heading_deg: float | None = field(default=None, metadata=meta(
        "heading on the ground before takeoff (default: towards the first target point)", min=0.0, max=360.0))

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.lat_deg, self.lon_deg, self.alt_amsl_m)


@dataclass(frozen=True)
class Point:
    """A target point: ENU offsets from Home or latitude/longitude; altitude above Home."""

    e_m: float | None = field(default=None, metadata=meta("east of Home", min=-100000.0, max=100000.0))
    n_m: float | None = field(default=None, metadata=meta("north of Home", min=-100000.0, max=100000.0))
    lat_deg: float | None = field(default=None, metadata=meta("latitude", min=-90.0, max=90.0))
    lon_deg: float | None = field(default=None, metadata=meta("longitude", min=-180.0, max=180.0))
    alt_m: float | None = field(default=None, metadata=meta("altitude above Home (default: mission.cruise_alt_m)",
                                                            min=0.0, max=5000.0))
    name: str = field(default="", metadata=meta("label"))

    def validate(self) -> tuple[str, str] | None:
        return _position_problem(self)


@dataclass(frozen=True)
class MissionSpec:
    cruise_alt_m: float = field(default=50.0, metadata=meta("altitude of target points without alt_m", min=5.0,
                                                            max=2000.0))
    takeoff_alt_m: float = field(default=30.0, metadata=meta("NAV_TAKEOFF altitude", min=5.0, max=2000.0))
    acceptance_radius_m: float = field(default=15.0, metadata=meta("waypoint acceptance radius", min=1.0,
                                                                   max=500.0))
    file: str = field(default="", metadata=meta(
        "mission file (.plan/.waypoints) instead of [[tp]] entries; relative to this scenario file"))


@dataclass(frozen=True)
class ObstacleSpec:
    kind: Literal["cylinder", "box", "sphere"] = field(metadata=meta("shape"))
    e_m: float | None = field(default=None, metadata=meta("centre east of Home", min=-100000.0, max=100000.0))
    n_m: float | None = field(default=None, metadata=meta("centre north of Home", min=-100000.0, max=100000.0))
    lat_deg: float | None = field(default=None, metadata=meta("centre latitude", min=-90.0, max=90.0))
    lon_deg: float | None = field(default=None, metadata=meta("centre longitude", min=-180.0, max=180.0))
    radius_m: float | None = field(default=None, metadata=meta("cylinder or sphere radius", min=0.1, max=10000.0))
    base_m: float = field(default=0.0, metadata=meta("cylinder/box bottom, above Home", min=-1000.0, max=10000.0))
    top_m: float | None = field(default=None, metadata=meta("cylinder/box top, above Home", min=-1000.0,
                                                            max=10000.0))
    size_e_m: float | None = field(default=None, metadata=meta("box size along its east axis", min=0.1,
                                                               max=100000.0))
    size_n_m: float | None = field(default=None, metadata=meta("box size along its north axis", min=0.1,
                                                               max=100000.0))
    yaw_deg: float = field(default=0.0, metadata=meta("box rotation, clockwise from north", min=-360.0, max=360.0))
    alt_m: float | None = field(default=None, metadata=meta("sphere centre altitude above Home", min=-1000.0,
                                                            max=10000.0))
    name: str = field(default="", metadata=meta("label"))

    def validate(self) -> tuple[str, str] | None:
        problem = _position_problem(self)
        if problem:
            return problem
        need = {"cylinder": ("radius_m", "top_m"), "box": ("size_e_m", "size_n_m", "top_m"),
                "sphere": ("radius_m", "alt_m")}[self.kind]
        for key in need:
            if getattr(self, key) is None:
                return key, f"missing required key for a {self.kind}"
        unused = {"cylinder": ("size_e_m", "size_n_m", "alt_m"), "box": ("radius_m", "alt_m"),
                  "sphere": ("size_e_m", "size_n_m", "top_m")}[self.kind]
        for key in unused:
            if getattr(self, key) is not None:
                return key, f"not used by a {self.kind}"
        if self.top_m is not None and self.top_m <= self.base_m:
            return "top_m", f"found {self.top_m!r}, expected a value above base_m ({self.base_m})"
        return None


@dataclass(frozen=True)
class VehicleSpec:
    cruise_m_s: float = field(default=10.0, metadata=meta("cruise airspeed (X8: 10 m/s)", min=3.0, max=60.0))
    airspeed_min_m_s: float = field(default=7.0, metadata=meta("minimum airspeed", min=2.0, max=60.0))
    airspeed_max_m_s: float = field(default=16.0, metadata=meta("maximum airspeed", min=3.0, max=80.0))
    bank_limit_deg: float = field(default=45.0, metadata=meta("bank limit (ROLL_LIMIT_DEG)", min=5.0, max=80.0))
    climb_max_m_s: float = field(default=3.0, metadata=meta("maximum climb rate", min=0.5, max=30.0))
    sink_max_m_s: float = field(default=4.0, metadata=meta("maximum sink rate", min=0.5, max=30.0))
    loiter_radius_m: float = field(default=40.0, metadata=meta("WP_LOITER_RAD (negative: counter-clockwise)",
                                                               min=-1000.0, max=1000.0))
    wp_radius_m: float = field(default=15.0, metadata=meta("WP_RADIUS", min=1.0, max=500.0))
    navl1_period_s: float = field(default=15.0, metadata=meta(
        "NAVL1_PERIOD (SITL's plane.parm: 15; ArduPlane's own default: 17): with the speed, how tight AUTO "
        "and GUIDED turn", min=1.0, max=60.0))
    params: dict[str, float] = field(default_factory=dict, metadata=meta(
        "further ArduPlane parameters by name, e.g. { FS_GCS_ENABL = 1, STICK_MIXING = 0 }"))
    # The airframe at full throttle: ArduPlane's NAV_TAKEOFF runs at full throttle, past AIRSPEED_MAX and
    # TECS_CLMB_MAX (SITL's plane: 0 to 20 m/s in ~3 s on the ground, ~7.5 m/s climb, ~28 m/s at 30 m).
    takeoff_airspeed_m_s: float = field(default=29.0, metadata=meta(
        "airspeed reached in the full-throttle takeoff climb (built-in simulator; SITL's plane: ~28)", min=3.0,
        max=80.0))
    takeoff_climb_m_s: float = field(default=7.5, metadata=meta(
        "climb rate in the full-throttle takeoff (built-in simulator; SITL's plane: ~7.5)", min=0.5, max=30.0))

    def validate(self) -> tuple[str, str] | None:
        if not self.airspeed_min_m_s <= self.cruise_m_s <= self.airspeed_max_m_s:
            return "cruise_m_s", (f"found {self.cruise_m_s!r}, expected between airspeed_min_m_s "
                                  f"({self.airspeed_min_m_s}) and airspeed_max_m_s ({self.airspeed_max_m_s})")
        from pathguard.sim.params import Params
        known = Params()
        for name in self.params:
            if known.canonical(name) is None:
                return f"params.{name}", "not a parameter the simulator models"
        return None

    def param_overrides(self) -> dict[str, float]:
        return {"AIRSPEED_CRUISE": self.cruise_m_s, "AIRSPEED_MIN": self.airspeed_min_m_s,
                "AIRSPEED_MAX": self.airspeed_max_m_s, "ROLL_LIMIT_DEG": self.bank_limit_deg,
                "TECS_CLMB_MAX": self.climb_max_m_s, "TECS_SINK_MAX": self.sink_max_m_s,
                "WP_LOITER_RAD": self.loiter_radius_m, "WP_RADIUS": self.wp_radius_m,
                "NAVL1_PERIOD": self.navl1_period_s, **self.params}


@dataclass(frozen=True)
class LidarSpec:
    rate_hz: float = field(default=500.0, metadata=meta("readings per second over all directions", min=1.0,
                                                        max=10000.0))
    max_range_m: float = field(default=40.0, metadata=meta("longest range reported (LIDAR-Lite v3: 40 m)",
                                                           min=1.0, max=500.0))
    noise_m: float = field(default=0.02, metadata=meta("Gaussian range noise (1 sigma)", min=0.0, max=10.0))
    dropout_p: float = field(default=0.0, metadata=meta("probability a reading is lost", min=0.0, max=1.0))


@dataclass(frozen=True)
class WindSpec:
    speed_m_s: float = field(default=0.0, metadata=meta("steady wind speed", min=0.0, max=50.0))
    from_deg: float = field(default=0.0, metadata=meta("direction the wind blows from, clockwise from north",
                                                       min=0.0, max=360.0))
    turbulence_m_s: float = field(default=0.0, metadata=meta("gust standard deviation", min=0.0, max=20.0))

    def sitl_params(self) -> dict[str, float]:
        """The same wind for ArduPilot's SITL (SIM_WIND_DIR is where it blows from, like ``from_deg``)."""
        return {"SIM_WIND_SPD": self.speed_m_s, "SIM_WIND_DIR": self.from_deg, "SIM_WIND_TURB": self.turbulence_m_s}

    def make(self, seed: int = 0) -> Wind:
        to = math.radians(self.from_deg + 180.0)
        return Wind(self.speed_m_s * math.sin(to), self.speed_m_s * math.cos(to), self.turbulence_m_s, seed)


@dataclass(frozen=True)
class WorldSpec:
    ground: bool = field(default=False, metadata=meta("flat ground at Home's altitude is visible to the LIDAR"))


@dataclass(frozen=True)
class FaultSpec:
    kind: FaultKind = field(metadata=meta("what goes wrong"))
    at_s: float | None = field(default=None, metadata=meta("simulated time it starts", min=0.0))
    trigger: Trigger | None = field(default=None, metadata=meta("event it starts at, instead of at_s"))
    delay_s: float = field(default=0.0, metadata=meta("seconds after the trigger", min=0.0))
    duration_s: float | None = field(default=None, metadata=meta(
        "how long it lasts: simulated s (link_drop and worker_hang: wall s, as the timeouts they must outlast)",
        min=0.0))
    seq: int | None = field(default=None, metadata=meta("upload_reject: the mission item refused", min=0))
    result: Literal["error", "denied", "invalid", "no_space", "timeout"] = field(default="error", metadata=meta(
        "upload_reject: the MISSION_ACK sent, or 'timeout' (no answer)"))
    mode: PlaneMode | None = field(default=None, metadata=meta("mode_override: the mode the pilot selects"))
    ratio: float | None = field(default=None, metadata=meta("lidar_garbage: fraction of bad readings", min=0.0,
                                                            max=1.0))
    range_m: float | None = field(default=None, metadata=meta("lidar_spike: the false range", min=0.0))
    count: int = field(default=1, metadata=meta("lidar_spike: readings affected; others: repetitions", min=1))
    sector: Literal["head", "up", "down", "left", "right"] | None = field(default=None, metadata=meta(
        "lidar faults: only this direction (default: all)"))

    def validate(self) -> tuple[str, str] | None:
        if (self.at_s is None) == (self.trigger is None):
            return "at_s", "give exactly one of at_s or trigger"
        if self.kind in NEEDS_DURATION and self.duration_s is None:
            return "duration_s", f"missing required key for {self.kind}"
        if self.kind == "mode_override" and self.mode is None:
            return "mode", "missing required key for mode_override"
        if self.kind == "lidar_garbage" and self.ratio is None:
            return "ratio", "missing required key for lidar_garbage"
        if self.kind == "lidar_spike" and self.range_m is None:
            return "range_m", "missing required key for lidar_spike"
        return None

    @property
    def mode_number(self) -> int | None:
        return None if self.mode is None else MODE_NUMBERS[self.mode]


@dataclass(frozen=True)
class ExpectSpec:
    """What the scenario is built to show (checked by tests; informative for readers)."""

    leg: tuple[int, ...] = field(default=(), metadata=meta("the leg with the first obstacle: [from, to], 0 = Home"))
    pattern: str = field(default="", metadata=meta(
        "blocked sectors when the head first blocks, bits left right up down head (Table 1 order)"))
    decision: Literal["", "proceed", "left", "right", "climb", "sharp_climb"] = field(default="", metadata=meta(
        "the Table 1 decision for that pattern"))
    divert_to: int | None = field(default=None, metadata=meta("the TP the NN reroute diverts to"))
    order: tuple[int, ...] = field(default=(), metadata=meta("TPs in the order flown after the reroute"))

    def validate(self) -> tuple[str, str] | None:
        if self.leg and len(self.leg) != 2:
            return "leg", f"found {list(self.leg)!r}, expected [from, to]"
        if self.pattern and (len(self.pattern) != 5 or set(self.pattern) - {"0", "1"}):
            return "pattern", f"found {self.pattern!r}, expected five 0/1 characters (left right up down head)"
        return None


@dataclass(frozen=True)
class Scenario:
    name: str = field(default="", metadata=meta("short name"))
    description: str = field(default="", metadata=meta("what this scenario shows"))
    home: HomeSpec = field(default_factory=HomeSpec)
    mission: MissionSpec = field(default_factory=MissionSpec)
    tp: tuple[Point, ...] = field(default=(), metadata=meta("target points, in the planned order"))
    obstacle: tuple[ObstacleSpec, ...] = field(default=(), metadata=meta("obstacles"))
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)
    lidar: LidarSpec = field(default_factory=LidarSpec)
    wind: WindSpec = field(default_factory=WindSpec)
    world: WorldSpec = field(default_factory=WorldSpec)
    fault: tuple[FaultSpec, ...] = field(default=(), metadata=meta("faults to inject"))
    expect: ExpectSpec = field(default_factory=ExpectSpec)
    source: str = field(default="<scenario>", metadata=meta("", internal=True))

    def validate(self) -> tuple[str, str] | None:
        if self.tp and self.mission.file:
            return "mission.file", "give either [[tp]] entries or mission.file, not both"
        if not self.tp and not self.mission.file:
            return "tp", "missing: give [[tp]] entries or mission.file"
        for i, leg_end in enumerate(self.expect.leg):
            if not 0 <= leg_end <= len(self.tp):
                return f"expect.leg[{i}]", f"found {leg_end!r}, expected 0..{len(self.tp)}"
        return None

    @property
    def frame(self) -> LocalFrame:
        return LocalFrame(*self.home.as_tuple())

    @property
    def tps(self) -> tuple[Point, ...]:
        return self.tp

    @property
    def obstacles(self) -> tuple[ObstacleSpec, ...]:
        return self.obstacle

    @property
    def faults(self) -> tuple[FaultSpec, ...]:
        return self.fault

    def tp_enu(self) -> list[tuple[float, float, float]]:
        """Each TP as (east, north, altitude above Home) metres."""
        return [(*_en(p, self.frame), p.alt_m if p.alt_m is not None else self.mission.cruise_alt_m) for p in self.tp]

    def mission_path(self) -> Path | None:
        if not self.mission.file:
            return None
        path = Path(self.mission.file).expanduser()
        return path if path.is_absolute() else Path(self.source).resolve().parent / path

    def make_world(self) -> World:
        frame = self.frame
        out: list[Obstacle] = []
        for o in self.obstacle:
            e, n = _en(o, frame)
            if o.kind == "cylinder":
                assert o.radius_m is not None and o.top_m is not None
                out.append(Cylinder(e, n, o.radius_m, o.base_m, o.top_m, o.name))
            elif o.kind == "box":
                assert o.size_e_m is not None and o.size_n_m is not None and o.top_m is not None
                out.append(Box(e, n, o.size_e_m, o.size_n_m, o.base_m, o.top_m, o.yaw_deg, o.name))
            else:
                assert o.radius_m is not None and o.alt_m is not None
                out.append(Sphere(e, n, o.alt_m, o.radius_m, o.name))
        return World(out, ground=self.world.ground)

    def initial_heading_deg(self) -> float:
        if self.home.heading_deg is not None:
            return self.home.heading_deg
        tps = self.tp_enu()
        if not tps or math.hypot(tps[0][0], tps[0][1]) < 1e-6:
            return 0.0
        return math.degrees(math.atan2(tps[0][0], tps[0][1])) % 360.0


def _position_problem(obj: Point | ObstacleSpec) -> tuple[str, str] | None:
    enu = obj.e_m is not None or obj.n_m is not None
    geo = obj.lat_deg is not None or obj.lon_deg is not None
    if enu and geo:
        return "lat_deg", "give either e_m/n_m or lat_deg/lon_deg, not both"
    if enu and (obj.e_m is None or obj.n_m is None):
        return ("n_m" if obj.n_m is None else "e_m"), "missing: e_m and n_m go together"
    if geo and (obj.lat_deg is None or obj.lon_deg is None):
        return ("lon_deg" if obj.lon_deg is None else "lat_deg"), "missing: lat_deg and lon_deg go together"
    if not enu and not geo:
        return "e_m", "missing position: give e_m/n_m or lat_deg/lon_deg"
    return None


def _en(obj: Point | ObstacleSpec, frame: LocalFrame) -> tuple[float, float]:
    if obj.e_m is not None and obj.n_m is not None:
        return float(obj.e_m), float(obj.n_m)
    v = frame.en(obj.lat_deg, obj.lon_deg)
    return float(v[0]), float(v[1])


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file; a bare name is looked up in config/scenarios/."""
    path = Path(path)
    if not path.exists() and not path.suffix and (SCENARIO_DIR / f"{path}.toml").exists():
        path = SCENARIO_DIR / f"{path}.toml"
    data = schema.read_toml(path, ScenarioError)
    scenario = schema.load(Scenario, data, path, ScenarioError)
    scenario = replace(scenario, source=str(path), name=scenario.name or path.stem)
    mission = scenario.mission_path()
    if mission is not None and not mission.exists():
        raise ScenarioError(path, "mission.file", f"file not found: {mission}")
    return scenario
