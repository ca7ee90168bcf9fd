"""Mission items for ArduPlane (MAVSDK mission_raw) and the field-by-field check of a download.

Layout, as ArduPlane needs it: seq 0 is a placeholder that ArduPilot replaces with Home; NAV_TAKEOFF
at seq 1 when the mission is flown from the ground; one NAV_WAYPOINT per route point; then
NAV_RETURN_TO_LAUNCH or a final waypoint over Home. Every field is written the way ArduPlane stores
it (AP_Mission keeps a waypoint's acceptance radius as a whole number of metres <= 255 and drops
param1/param4; altitudes are centimetres), so a faithful read-back compares equal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

from mavsdk.plugins.mission_raw import MissionItem

from pathguard.configuration import MissionConfig
from pathguard.geodesy import LocalFrame

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
TAKEOFF_MIN_PITCH_DEG = 12.0  # NAV_TAKEOFF param1 on Plane: minimum climb pitch

# MISSION_ITEM_INT frames that mean the same thing (the _INT spellings are deprecated aliases).
_SAME_FRAME = {5: 0, 6: 3, 11: 10}
T = TypeVar("T")
_FIELDS = ("frame", "command", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z",
           "mission_type")
_PARAM_TOL = 1e-3  # float32 round trip
_ALT_TOL_M = 0.011  # ArduPilot stores altitudes in centimetres


@dataclass(frozen=True)
class Mismatch:
    """One difference between the mission sent and the mission read back."""

    seq: int
    field: str
    expected: float | int | None
    actual: float | int | None

    def __str__(self) -> str:
        return f"item {self.seq} {self.field}: expected {self.expected!r}, read back {self.actual!r}"


def _deg_e7(deg: float) -> int:
    return round(deg * 1e7)


def _as_latlon_alt(route: Sequence[Sequence[float]], frame: LocalFrame | None,
                   default_alt_m: float) -> list[tuple[float, float, float]]:
    points = []
    for i, p in enumerate(route):
        if len(p) not in (2, 3):
            raise ValueError(f"route point {i}: expected 2 or 3 coordinates, found {len(p)}")
        alt = float(p[2]) if len(p) == 3 else default_alt_m
        if frame is None:
            lat, lon = float(p[0]), float(p[1])
        else:
            lat_a, lon_a, _ = frame.to_geodetic([float(p[0]), float(p[1])])
            lat, lon = float(lat_a), float(lon_a)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or not math.isfinite(alt):
            raise ValueError(f"route point {i}: not a valid position ({lat}, {lon}, {alt})")
        points.append((lat, lon, alt))
    return points


def build_mission_items(route: Sequence[Sequence[float]], mission_cfg: MissionConfig,
                        frame: LocalFrame | None = None, *, home: tuple[float, float] | None = None,
                        accept_m: Sequence[float | None] | None = None) -> list[MissionItem]:
    """MissionRaw items for a route: ENU metres (e, n[, up]) in ``frame``, else (lat, lon[, alt_rel_m]).

    Altitudes are metres above Home (``mission_cfg.cruise_alt_m`` unless a point carries its own).
    Home is ``frame``'s origin, or ``home`` (needed for the placeholder and a final Home waypoint).
    ``accept_m``: per route point, its acceptance radius (None: ``mission_cfg.acceptance_radius_m``).
    """
    points = _as_latlon_alt(route, frame, mission_cfg.cruise_alt_m)
    if not points:
        raise ValueError("route is empty")
    if home is None and frame is not None:
        home = (frame.lat_deg, frame.lon_deg)
    if home is None and mission_cfg.return_home == "waypoint":
        raise ValueError("return_home = 'waypoint' needs Home (a frame or home=(lat, lon))")
    home_xy = (_deg_e7(home[0]), _deg_e7(home[1])) if home is not None else (
        _deg_e7(points[0][0]), _deg_e7(points[0][1]))
    if accept_m is not None and len(accept_m) != len(points):
        raise ValueError(f"accept_m: one radius per route point expected ({len(points)}), found {len(accept_m)}")

    def stored(radius_m: float | None) -> float:
        return float(min(255, max(1, round(mission_cfg.acceptance_radius_m if radius_m is None else radius_m))))

    radius = stored(None)

    def item(command: int, frame_id: int, x: int, y: int, z: float, p1: float = 0.0,
             p2: float = 0.0) -> MissionItem:
        return MissionItem(0, frame_id, command, 0, 1, p1, p2, 0.0, 0.0, x, y, float(z), 0)

    items = [item(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, *home_xy, 0.0)]  # replaced by Home
    if mission_cfg.takeoff:
        items.append(item(MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT, *home_xy,
                          round(mission_cfg.takeoff_alt_m, 2), p1=TAKEOFF_MIN_PITCH_DEG))
    for k, (lat, lon, alt) in enumerate(points):
        items.append(item(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, _deg_e7(lat), _deg_e7(lon),
                          round(alt, 2), p2=stored(accept_m[k]) if accept_m is not None else radius))
    if mission_cfg.return_home == "rtl":
        items.append(item(MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_GLOBAL, 0, 0, 0.0))
    else:
        items.append(item(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, *home_xy,
                          round(mission_cfg.cruise_alt_m, 2), p2=radius))
    return renumber(items)


def with_home_passes(route: Sequence[T], home: T, mission_cfg: MissionConfig, *, takeoff: bool) -> list[T]:
    """The tour as ArduPlane must fly it: over Home first after a takeoff (NAV_TAKEOFF ends 150-200 m out
    along the takeoff heading, then goes direct to the next item) when ``start_at_home``, and over Home
    last before the RTL (RTL flies direct from wherever the turn at the last TP ends, 15-20 m off the
    planned line; a waypoint leg is tracked). ``home`` is Home in whatever form ``route`` holds."""
    head = [home] if takeoff and mission_cfg.start_at_home else []
    tail = [home] if mission_cfg.return_home == "rtl" else []
    return [*head, *route, *tail]


# SITL's plane at full throttle: airborne ~35 m down the runway, then ~0.29 m up per metre flown (30 m up at
# 115-137 m out, the takeoff done at 135-160 m).
TAKEOFF_RUN_M = 35.0
TAKEOFF_CLIMB_GRADIENT = 0.29
TAKEOFF_END_SPREAD_M = 40.0  # how far beyond that estimate NAV_TAKEOFF may end: the turn point lies further on
ON_THE_LINE = math.sin(math.radians(15.0))  # a first point this close to the takeoff line's bearing: turn left
TAKEOFF_TURN_MIN_M = 50.0  # the climb ends fast (SITL's plane at 28-30 m/s, whatever its cruise): a wide turn


def takeoff_turn_point(heading_deg: float, first_xy: Sequence[float], takeoff_alt_m: float,
                       radius_m: float) -> tuple[float, float]:
    """A waypoint that decides which way the aircraft turns back over Home after NAV_TAKEOFF (ENU metres).

    NAV_TAKEOFF climbs straight along ``heading_deg`` and leaves Home dead astern: ArduPlane then turns either
    way (a sub-metre drift in the climb decides; SITL's plane went right in 9 of 12 flights). This point lies
    ahead of where the climb ends and a turn radius (at least TAKEOFF_TURN_MIN_M) to the side away from the
    tour's first point ``first_xy`` (left when that lies within 15 degrees of the takeoff line, ahead or
    astern, where the heading's last tenth of a degree would decide): the aircraft turns that way to it, and
    comes back over Home headed to the side of the first point."""
    h = math.radians(heading_deg)
    ahead = (math.sin(h), math.cos(h))
    right = (ahead[1], -ahead[0])
    aside = first_xy[0] * right[0] + first_xy[1] * right[1]
    side = 1.0 if aside < -ON_THE_LINE * math.hypot(*first_xy) else -1.0
    r = max(radius_m, TAKEOFF_TURN_MIN_M)
    out = TAKEOFF_RUN_M + takeoff_alt_m / TAKEOFF_CLIMB_GRADIENT + TAKEOFF_END_SPREAD_M + r
    return (ahead[0] * out + side * r * right[0], ahead[1] * out + side * r * right[1])


def renumber(items: Sequence[MissionItem]) -> list[MissionItem]:
    """Copies with seq 0..N-1 and exactly one current item (seq 0), as MAVSDK requires."""
    out = []
    for seq, it in enumerate(items):
        out.append(MissionItem(seq, it.frame, it.command, 1 if seq == 0 else 0, it.autocontinue,
                               it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                               it.mission_type))
    return out


def copy_items(items: Sequence[MissionItem]) -> tuple[MissionItem, ...]:
    """Detached copies (MissionItem is mutable), so a kept mission cannot change under us."""
    return tuple(MissionItem(it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                             it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)
                 for it in items)


def _norm(field: str, value: float | int) -> float | int:
    if field == "frame":
        return _SAME_FRAME.get(int(value), int(value))
    return value


def _equal(field: str, a: float | int, b: float | int) -> bool:
    a, b = _norm(field, a), _norm(field, b)
    if field in ("x", "y", "frame", "command", "autocontinue", "mission_type"):
        return int(a) == int(b)
    fa, fb = float(a), float(b)
    if math.isnan(fa) or math.isnan(fb):
        return math.isnan(fa) and math.isnan(fb)
    return abs(fa - fb) <= (_ALT_TOL_M if field == "z" else _PARAM_TOL)


def compare_missions(expected: Sequence[MissionItem], actual: Sequence[MissionItem]) -> list[Mismatch]:
    """Every difference between sent and read-back items, item 0 (Home) and ``current`` excepted."""
    out: list[Mismatch] = []
    if len(expected) != len(actual):
        out.append(Mismatch(-1, "count", len(expected), len(actual)))
    for want, got in zip(expected, actual, strict=False):
        if want.seq != got.seq:
            out.append(Mismatch(want.seq, "seq", want.seq, got.seq))
            continue
        if want.seq == 0:
            continue  # ArduPilot answers Home here
        for field in _FIELDS:
            a, b = getattr(want, field), getattr(got, field)
            if not _equal(field, a, b):
                out.append(Mismatch(want.seq, field, a, b))
    return out


def item_summary(item: MissionItem) -> dict:
    """A JSON-friendly view of one item."""
    names = {MAV_CMD_NAV_WAYPOINT: "NAV_WAYPOINT", MAV_CMD_NAV_TAKEOFF: "NAV_TAKEOFF",
             MAV_CMD_NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH"}
    return {"seq": item.seq, "command": names.get(item.command, item.command), "frame": item.frame,
            "lat_deg": item.x / 1e7, "lon_deg": item.y / 1e7, "alt_m": item.z,
            "param1": item.param1, "param2": item.param2}
