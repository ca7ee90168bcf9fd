"""pathguard's configuration: one TOML file loaded into typed, frozen dataclasses.

Every key is documented where it is declared (``meta(doc, min=, max=)``); ``config/pathguard.toml``
carries the same text as comments. Unknown keys and bad values are ``ConfigError`` naming the
file, the key path (``lidar.rate_hz``), the value found and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

from pathguard import schema
from pathguard.errors import ConfigError
from pathguard.schema import meta

REPO_CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
DEFAULT_CONFIG_PATH = REPO_CONFIG_DIR / "pathguard.toml"
SYSTEM_CONFIG_PATH = Path("/etc/pathguard/pathguard.toml")

SECTOR_NAMES = ("head", "up", "down", "left", "right")
Decision = Literal["proceed", "left", "right", "climb", "sharp_climb"]


@dataclass(frozen=True)
class AutopilotConfig:
    url: str = field(default="udpin://0.0.0.0:14550", metadata=meta(
        "MAVSDK connection URL: udpin://0.0.0.0:14550 (SITL/MAVProxy), tcpout://127.0.0.1:5760, "
        "serial:///dev/ttyAMA0:921600"))
    connect_timeout_s: float = field(default=30.0, metadata=meta(
        "how long to wait for the autopilot's first heartbeat", min=0.1))
    ready_timeout_s: float = field(default=60.0, metadata=meta(
        "how long to wait for a valid position and home (ArduPlane needs ~20 s after boot)", min=0.1))
    arm_timeout_s: float = field(default=60.0, metadata=meta(
        "how long to keep asking to arm while the autopilot's pre-arm checks refuse (each PreArm reason "
        "is logged)", min=0.0))
    heartbeat_timeout_s: float = field(default=3.0, metadata=meta(
        "no HEARTBEAT for this long means the link is lost", min=0.1))
    require_arduplane: bool = field(default=True, metadata=meta(
        "refuse an autopilot that is not a fixed-wing ArduPilot"))
    system_id: int = field(default=1, metadata=meta(
        "our MAVLink system id (the companion shares the vehicle's system id)", min=1, max=254))
    component_id: int = field(default=195, metadata=meta(
        "our MAVLink component id (195 = MAV_COMP_ID_PATHPLANNER)", min=1, max=255))
    gcs_system_id: int = field(default=255, metadata=meta(
        "the autopilot's GCS system id (MAV_GCS_SYSID / SYSID_MYGCS): RC overrides are sent as it, "
        "heartbeats never are", min=1, max=255))
    item_timeout_s: float = field(default=0.5, metadata=meta(
        "mission protocol: per-item timeout on a fast link (scaled up on slow links)", min=0.05))
    upload_retries: int = field(default=3, metadata=meta(
        "mission upload attempts before falling back to the last verified mission", min=1, max=20))
    stream_rate_hz: float = field(default=10.0, metadata=meta(
        "telemetry rate requested for position and attitude", min=1.0, max=50.0))


@dataclass(frozen=True)
class MissionConfig:
    file: str = field(default="missions/figure6.plan", metadata=meta(
        "mission file (.plan or .waypoints) whose waypoints are the target points; a relative "
        "path is looked up beside this config file, then in the working directory"))
    cruise_alt_m: float = field(default=50.0, metadata=meta(
        "cruise altitude above Home for every target point", min=5.0, max=2000.0))
    takeoff_alt_m: float = field(default=30.0, metadata=meta(
        "NAV_TAKEOFF altitude above Home", min=5.0, max=2000.0))
    takeoff: bool = field(default=True, metadata=meta(
        "start the uploaded mission with NAV_TAKEOFF (a mission flown from the ground)"))
    acceptance_radius_m: float = field(default=15.0, metadata=meta(
        "waypoint acceptance radius (NAV_WAYPOINT param 2)", min=1.0, max=500.0))
    start_at_home: bool = field(default=True, metadata=meta(
        "after the takeoff, fly over Home first, so the tour's first leg starts at Home as planned (ArduPlane's "
        "NAV_TAKEOFF ends 150-200 m out along the takeoff heading, then goes direct to the next item); with the "
        "takeoff heading known, a waypoint beside the climb-out decides which way it turns back (away from the "
        "first TP)"))
    return_home: Literal["rtl", "waypoint"] = field(default="rtl", metadata=meta(
        "end the mission with a waypoint over Home then NAV_RETURN_TO_LAUNCH ('rtl'), or a final waypoint at "
        "Home only"))


@dataclass(frozen=True)
class SectorConfig:
    azimuth_deg: float = field(default=0.0, metadata=meta(
        "centre azimuth in the body frame, clockwise from the nose", min=-180.0, max=180.0))
    elevation_deg: float = field(default=0.0, metadata=meta(
        "centre elevation, up positive", min=-90.0, max=90.0))
    half_width_deg: float = field(default=10.0, metadata=meta(
        "readings within this angle of the centre belong to the sector", min=0.5, max=90.0))


def _default_sectors() -> dict[str, SectorConfig]:
    return {
        "head": SectorConfig(0.0, 0.0, 15.0),  # holds head_fan_deg either side
        "up": SectorConfig(0.0, 45.0),
        "down": SectorConfig(0.0, -45.0),
        "left": SectorConfig(-45.0, 0.0),
        "right": SectorConfig(45.0, 0.0),
    }


@dataclass(frozen=True)
class LidarConfig:
    driver: Literal["sim", "tfmini", "sf45b", "lidarlite"] = field(default="sim", metadata=meta(
        "sensor driver: sim (ray-cast against a world), tfmini (Benewake UART), sf45b "
        "(LightWare UART), lidarlite (Garmin LIDAR-Lite v3 on I2C)"))
    port: str = field(default="/dev/ttyUSB0", metadata=meta("serial device of a UART sensor"))
    baud: int = field(default=115200, metadata=meta("serial baud rate", min=1200, max=3000000))
    i2c_bus: int = field(default=1, metadata=meta("I2C bus number of the LIDAR-Lite", min=0, max=255))
    i2c_address: int = field(default=0x62, metadata=meta("I2C address of the LIDAR-Lite",
                                                         min=0x03, max=0x77))
    rate_hz: float = field(default=500.0, metadata=meta(
        "readings per second over all five directions", min=1.0, max=10000.0))
    max_range_m: float = field(default=40.0, metadata=meta(
        "longest range the sensor reports (LIDAR-Lite v3: 40 m)", min=1.0, max=500.0))
    block_mode: Literal["turn", "range", "ttc"] = field(default="turn", metadata=meta(
        "head blocked when closer than a turn at the current speed (groundspeed, or true airspeed where faster) and "
        "the autopilot's bank limit needs "
        "to pass by avoidance.safety_radius_m ('turn', never below block_range_m), or when range < "
        "block_range_m ('range'), or time to collision < block_ttc_s ('ttc')"))
    block_range_m: float = field(default=20.0, metadata=meta(
        "a direction is blocked below this range (paper: 20 m = 2 s at 10 m/s); in 'turn' mode the least "
        "block range", min=0.5))
    block_ttc_s: float = field(default=2.0, metadata=meta(
        "time-to-collision threshold when block_mode = 'ttc'", min=0.1))
    clear_hysteresis_m: float = field(default=3.0, metadata=meta(
        "a blocked direction clears only beyond block range + this margin", min=0.0))
    debounce_readings: int = field(default=3, metadata=meta(
        "consecutive readings needed to change a direction's state", min=1, max=100))
    stale_ms: float = field(default=200.0, metadata=meta(
        "a direction with no valid reading for this long is unhealthy", min=1.0))
    sweep_dwell_ms: float = field(default=2.0, metadata=meta(
        "time the motorized pointer dwells on each direction", min=0.1))
    head_fan_deg: float = field(default=12.0, metadata=meta(
        "the motorized pointer's head visits alternate between the nose and this far left and right (where an "
        "obstacle's bulk lies, what stands beside the track); within head's half_width_deg; 0: the nose only",
        min=0.0, max=45.0))
    aim_limit_deg: float = field(default=30.0, metadata=meta(
        "how far the motorized pointer turns its five directions off the nose to aim head along the ground "
        "track (a crosswind's crab: asin(wind / airspeed)); 0: fixed to the nose", min=0.0, max=60.0))
    world: str = field(default="", metadata=meta(
        "driver = 'sim' against an external autopilot: the scenario file whose obstacles it sees"))
    sectors: dict[str, SectorConfig] = field(default_factory=_default_sectors, metadata=meta(
        "the five directions: head, up, down, left, right"))

    def validate(self) -> tuple[str, str] | None:
        missing = [s for s in SECTOR_NAMES if s not in self.sectors]
        extra = [s for s in self.sectors if s not in SECTOR_NAMES]
        if extra:
            return f"sectors.{extra[0]}", f"unknown sector, expected one of {', '.join(SECTOR_NAMES)}"
        if missing:
            return f"sectors.{missing[0]}", "missing sector (all five are required)"
        if self.head_fan_deg >= self.sectors["head"].half_width_deg:
            return "head_fan_deg", (f"{self.head_fan_deg:g} deg falls outside head's window "
                                    f"(sectors.head.half_width_deg = {self.sectors['head'].half_width_deg:g})")
        return None


@dataclass(frozen=True)
class TableRow:
    decision: Decision = field(metadata=meta("manoeuvre"))
    aileron_deg: float = field(default=0.0, metadata=meta("aileron deflection", min=-40.0, max=40.0))
    rudder_deg: float = field(default=0.0, metadata=meta("rudder deflection", min=-30.0, max=30.0))
    elevator_deg: float = field(default=0.0, metadata=meta("elevator deflection (negative = up)",
                                                           min=-30.0, max=30.0))
    throttle_pct: float = field(default=0.0, metadata=meta("throttle change", min=-100.0, max=100.0))


@dataclass(frozen=True)
class AvoidanceConfig:
    actuation: Literal["guided", "rc_override"] = field(default="guided", metadata=meta(
        "reflex manoeuvre as GUIDED reposition/altitude ('guided') or as surface deflections "
        "through RC override ('rc_override', for FBWA-style flight)"))
    safety_radius_m: float = field(default=15.0, metadata=meta(
        "obstacles are inflated by this radius for rerouting and replanning", min=0.0))
    temp_tp_offset_m: float = field(default=60.0, metadata=meta(
        "lateral offset of the NN reroute's temporary target points from the obstacle", min=1.0))
    climb_m: float = field(default=20.0, metadata=meta("altitude gain for 'climb'", min=1.0))
    takeoff_airspeed_hold: bool = field(default=True, metadata=meta(
        "at start-up set the autopilot's TKOFF_OPTIONS bit 0 (with an airspeed sensor) so that NAV_TAKEOFF's "
        "climb holds the airspeed pathguard asks instead of full throttle"))
    sharp_climb_m: float = field(default=40.0, metadata=meta("altitude gain for 'sharp_climb'",
                                                             min=1.0))
    obstacle_ttl_s: float = field(default=900.0, metadata=meta(
        "an obstacle not seen again for this long is forgotten", min=1.0))
    lidar_failsafe: Literal["continue_raised", "loiter", "rtl"] = field(
        default="continue_raised", metadata=meta(
            "when the LIDAR is unhealthy: keep flying the mission raised by failsafe_raise_m, "
            "loiter, or return to launch"))
    failsafe_raise_m: float = field(default=30.0, metadata=meta(
        "altitude added by the 'continue_raised' failsafe", min=0.0))
    table: dict[str, TableRow] = field(default_factory=dict, metadata=meta(
        "decision-table overrides keyed by the five bits in Table 1's order left, right, up, "
        "down, head (1 = blocked), e.g. [avoidance.table.00111] decision = \"right\""))

    def validate(self) -> tuple[str, str] | None:
        for key in self.table:
            if len(key) != 5 or set(key) - {"0", "1"}:
                return f"table.{key}", "expected five 0/1 characters (left right up down head)"
        return None


@dataclass(frozen=True)
class PlannerConfig:
    algorithm: Literal["sga", "nn", "random"] = field(default="sga", metadata=meta(
        "tour algorithm: sga (genetic algorithm with local search), nn (nearest neighbour), random"))
    preset: Literal["default", "paper"] = field(default="default", metadata=meta(
        "SGA parameter set: 'default' (tuned) or 'paper' (pop 10, 10 generations, Pc 0.8, Pm 0.01)"))
    population: int | None = field(default=None, metadata=meta("SGA population size", min=2))
    generations: int | None = field(default=None, metadata=meta("SGA generations", min=1))
    crossover_p: float | None = field(default=None, metadata=meta("SGA crossover probability Pc",
                                                                  min=0.0, max=1.0))
    mutation_p: float | None = field(default=None, metadata=meta("SGA mutation probability Pm",
                                                                 min=0.0, max=1.0))
    deadline_s: float = field(default=0.5, metadata=meta(
        "wall-time bound of one in-flight replan", min=0.001))
    worker_margin_s: float = field(default=0.5, metadata=meta(
        "a worker silent this long past its deadline is killed and restarted", min=0.01))
    seed: int | None = field(default=None, metadata=meta(
        "random seed for reproducible plans (omit for a fresh seed each run)"))
    flown_search_s: float = field(default=10.0, metadata=meta(
        "seconds the tour planned before takeoff is improved for the flight ArduPlane makes of it "
        "(turns, loops, waypoints taken early), after the SGA's shortest polyline; 0: the polyline's tour",
        min=0.0, max=600.0))
    passed_cost_m: float = field(default=0.0, metadata=meta(
        "metres the flight search counts for each TP its flight takes outside the acceptance radius (ArduPlane's "
        "'Passed waypoint'): 0 prices the length alone; about a loop's length (2 pi times the turn radius) makes "
        "it fly within the radius of a TP wherever a loop or less buys that", min=0.0, max=100000.0))
    accept_max_m: float = field(default=30.0, metadata=meta(
        "widest NAV_WAYPOINT acceptance radius the flight search may give the tour's TP waypoints before "
        "takeoff ([mission] acceptance_radius_m up to this, with passed_cost_m 0): ArduPlane turns for the next "
        "TP once inside it, so a fast aircraft turns early on arcs instead of swinging wide past its TPs; "
        "taken only where the predicted flight is shorter and leaves no more TPs outside acceptance_radius_m "
        "of its track; at most acceptance_radius_m: always that", min=0.0, max=255.0))


@dataclass(frozen=True)
class AircraftConfig:
    """The aircraft as `pathguard plan` predicts its flight and `pathguard check-config` sizes its speed for the
    sensor; in flight the autopilot's own values are read."""

    airspeed_m_s: float = field(default=10.0, metadata=meta("cruise airspeed (AIRSPEED_CRUISE)", min=1.0, max=100.0))
    airspeed_min_m_s: float = field(default=7.0, metadata=meta(
        "minimum airspeed (AIRSPEED_MIN): the slowest pathguard would fly for its sensor", min=1.0, max=100.0))
    bank_limit_deg: float = field(default=45.0, metadata=meta("bank limit (ROLL_LIMIT_DEG)", min=5.0, max=85.0))
    navl1_period_s: float = field(default=15.0, metadata=meta(
        "L1 navigation period (NAVL1_PERIOD; SITL's plane.parm 15, ArduPlane's own default 17): with the airspeed, "
        "how wide AUTO and GUIDED turn", min=1.0, max=60.0))
    navl1_damping: float = field(default=0.75, metadata=meta("L1 damping (NAVL1_DAMPING)", min=0.3, max=1.5))


@dataclass(frozen=True)
class LogConfig:
    level: Literal["debug", "info", "warning", "error"] = field(default="info", metadata=meta(
        "log level"))
    format: Literal["auto", "json", "console"] = field(default="auto", metadata=meta(
        "auto: console lines on a TTY, JSON lines otherwise (journald)"))
    state_dir: str = field(default="/var/lib/pathguard", metadata=meta(
        "flight records (tlog, events, summary) go here"))
    records_keep: int = field(default=20, metadata=meta("flight records kept", min=1))
    record_max_mb: float = field(default=200.0, metadata=meta(
        "flight records above this total size are rotated away", min=1.0))


@dataclass(frozen=True)
class ServiceConfig:
    ready_when: Literal["config", "link", "lidar"] = field(default="lidar", metadata=meta(
        "`pathguard run` tells systemd READY=1 once the config is loaded ('config'), also the autopilot "
        "link is up ('link'), or also the LIDAR is delivering ('lidar'); with 'lidar' the watchdog also "
        "needs readings to keep arriving. A bench setup without a sensor uses 'link'"))
    lidar_timeout_s: float = field(default=15.0, metadata=meta(
        "with ready_when = 'lidar': the first readings must arrive this long after the sensor is started "
        "(once the autopilot reports position and home), else the run fails and systemd restarts it", min=0.1))
    start_mission: bool = field(default=False, metadata=meta(
        "arm and start the uploaded mission in AUTO at start-up (SITL, bench); false leaves arming and "
        "AUTO to the pilot"))
    stop_timeout_s: float = field(default=4.0, metadata=meta(
        "SIGTERM/SIGINT: how long the orderly stop (overrides released, records flushed) may take before "
        "what is left is cancelled; keep it below the unit's TimeoutStopSec", min=0.5, max=60.0))


@dataclass(frozen=True)
class Config:
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    avoidance: AvoidanceConfig = field(default_factory=AvoidanceConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    aircraft: AircraftConfig = field(default_factory=AircraftConfig)
    log: LogConfig = field(default_factory=LogConfig)
    service: ServiceConfig = field(default_factory=ServiceConfig)
    source: str = field(default="<defaults>", metadata=meta("", internal=True))

    def resolve(self, relative: str) -> Path:
        """A path named in the config: relative to the config file's folder, else to the cwd."""
        path = Path(relative).expanduser()
        if path.is_absolute():
            return path
        base = REPO_CONFIG_DIR if self.source.startswith("<") else Path(self.source).resolve().parent
        beside = base / path
        return beside if beside.exists() or not path.exists() else path.resolve()


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a config file (``None``: the repo's default, else built-in defaults)."""
    if path is None:
        path = DEFAULT_CONFIG_PATH if DEFAULT_CONFIG_PATH.exists() else None
        if path is None:
            return Config()
    data = schema.read_toml(path, ConfigError)
    cfg = schema.load(Config, data, path, ConfigError)
    return replace(cfg, source=str(path))


def render_config(cfg: Config) -> str:
    """The effective configuration as commented TOML."""
    return schema.to_toml(cfg)
