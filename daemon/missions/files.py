"""Mission files: QGroundControl ``.plan`` (JSON) and QGC WPL 110 ``.waypoints`` (Mission Planner).

Reading keeps only what a tour needs: Home and the target points (every navigation command
with a location). Takeoff, RTL and other structure are rebuilt when a route is uploaded.
``.waypoints`` are parsed by pymavlink's ``mavwp``; errors name the file, the item and the problem.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil, mavwp

from pathguard.errors import MissionFileError
from pathguard.geodesy import LocalFrame

MAV = mavutil.mavlink
# Navigation commands whose location is a point the aircraft must visit.
TP_COMMANDS = frozenset({
    MAV.MAV_CMD_NAV_WAYPOINT,
    MAV.MAV_CMD_NAV_LOITER_UNLIM,
    MAV.MAV_CMD_NAV_LOITER_TURNS,
    MAV.MAV_CMD_NAV_LOITER_TIME,
    MAV.MAV_CMD_NAV_LOITER_TO_ALT,
    MAV.MAV_CMD_NAV_SPLINE_WAYPOINT,
})
FRAME_ABSOLUTE = (MAV.MAV_FRAME_GLOBAL, MAV.MAV_FRAME_GLOBAL_INT)
FRAME_RELATIVE = (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
DUPLICATE_M = 0.5  # two TPs closer than this are the same point entered twice
MIN_TPS = 2


@dataclass(frozen=True)
class GeoPoint:
    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


@dataclass(frozen=True)
class TargetPoint:
    """A point the mission must visit; ``alt_m`` is relative to Home."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    label: str


@dataclass(frozen=True)
class Mission:
    """Home (altitude AMSL) and the target points, in file order unless reordered."""

    source: str
    home: GeoPoint
    tps: tuple[TargetPoint, ...]

    @property
    def frame(self) -> LocalFrame:
        return LocalFrame(self.home.lat_deg, self.home.lon_deg, self.home.alt_m)

    def tps_xy(self) -> np.ndarray:
        """(n,2) east-north metres of the TPs around Home."""
        lat = np.array([tp.lat_deg for tp in self.tps])
        lon = np.array([tp.lon_deg for tp in self.tps])
        return self.frame.en(lat, lon)

    def points_xy(self) -> np.ndarray:
        """(n+1,2): Home at index 0, then the TPs — the input of a closed tour from Home."""
        return np.vstack([np.zeros((1, 2)), self.tps_xy()])

    def reordered(self, order: list[int]) -> Mission:
        """The same mission visiting TPs in ``order`` (indices into ``tps``)."""
        if sorted(order) != list(range(len(self.tps))):
            raise ValueError(f"order must be a permutation of range({len(self.tps)}), got {order}")
        return replace(self, tps=tuple(self.tps[i] for i in order))


def load_mission(path: str | Path) -> Mission:
    """Read a ``.plan`` or ``.waypoints`` file (chosen by content, not only by name)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFileError(path, "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(path, "", f"cannot read: {exc}") from None
    if text.lstrip().startswith("QGC WPL"):
        mission = _load_waypoints(path, text)
    elif path.suffix == ".waypoints" or text.lstrip()[:1] not in ("{", "["):
        raise MissionFileError(path, "line 1", "expected 'QGC WPL 110' (a .waypoints file) or a JSON .plan")
    else:
        mission = _load_plan(path, text)
    _check_tps(path, mission)
    return mission


def _check_coordinates(path: Path, where: str, lat: Any, lon: Any, alt: Any) -> tuple[float, float, float]:
    values = []
    for name, v in (("latitude", lat), ("longitude", lon), ("altitude", alt)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise MissionFileError(path, where, f"{name}: found {v!r}, expected a finite number")
        values.append(float(v))
    lat_f, lon_f, alt_f = values
    if not -90.0 <= lat_f <= 90.0:
        raise MissionFileError(path, where, f"latitude {lat_f} out of range [-90, 90]")
    if not -180.0 <= lon_f <= 180.0:
        raise MissionFileError(path, where, f"longitude {lon_f} out of range [-180, 180]")
    return lat_f, lon_f, alt_f


def _check_tps(path: Path, mission: Mission) -> None:
    if len(mission.tps) < MIN_TPS:
        raise MissionFileError(path, "", f"found {len(mission.tps)} target points, expected at least {MIN_TPS}")
    xy = mission.tps_xy()
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    d[np.tril_indices(len(xy))] = np.inf
    i, j = np.unravel_index(np.argmin(d), d.shape)
    if d[i, j] < DUPLICATE_M:
        a, b = mission.tps[i].label, mission.tps[j].label
        raise MissionFileError(path, b, f"duplicate point: the same location as {a} ({d[i, j]:.2f} m apart)")


def _load_plan(path: Path, text: str) -> Mission:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(path, f"line {exc.lineno} column {exc.colno}", f"not valid JSON: {exc.msg}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(path, "fileType", "expected a QGroundControl plan with \"fileType\": \"Plan\"")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(path, "mission", "missing the \"mission\" object")
    if mission.get("version") != 2:
        raise MissionFileError(path, "mission.version", f"found {mission.get('version')!r}, expected 2")
    home = mission.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise MissionFileError(path, "mission.plannedHomePosition", f"found {home!r}, expected [lat, lon, alt]")
    home_pt = GeoPoint(*_check_coordinates(path, "mission.plannedHomePosition", *home))
    items = mission.get("items")
    if not isinstance(items, list):
        raise MissionFileError(path, "mission.items", f"found {items!r}, expected an array of items")
    tps = []
    for index, item in enumerate(items):
        where = f"mission.items[{index}]"
        if not isinstance(item, dict):
            raise MissionFileError(path, where, f"found {item!r}, expected an object")
        if item.get("type") != "SimpleItem":
            raise MissionFileError(path, where, f"item type {item.get('type')!r} is not supported; "
                                   "expected SimpleItem (convert surveys to waypoints in QGroundControl)")
        command, frame, params = item.get("command"), item.get("frame"), item.get("params")
        if command not in TP_COMMANDS:
            continue
        if not isinstance(params, list) or len(params) != 7:
            raise MissionFileError(path, f"{where}.params", f"found {params!r}, expected 7 values")
        lat, lon, alt = _check_coordinates(path, where, params[4], params[5], params[6])
        tps.append(TargetPoint(lat, lon, _relative_alt(path, where, frame, alt, home_pt), f"TP {len(tps) + 1}"))
    return Mission(str(path), home_pt, tuple(tps))


def _relative_alt(path: Path, where: str, frame: Any, alt: float, home: GeoPoint) -> float:
    if frame in FRAME_RELATIVE:
        return alt
    if frame in FRAME_ABSOLUTE:
        return alt - home.alt_m
    raise MissionFileError(path, f"{where}.frame", f"found {frame!r}, expected 0 (absolute) or 3 (relative to Home)")


def _load_waypoints(path: Path, text: str) -> Mission:
    loader = mavwp.MAVWPLoader()
    try:
        loader.load(str(path))
    except (mavwp.MAVWPError, ValueError, IndexError) as exc:
        raise MissionFileError(path, _first_bad_line(text), f"{exc}") from None
    if loader.count() == 0:
        raise MissionFileError(path, "", "no items; expected Home at line 2 and target points after it")
    home_wp = loader.wp(0)
    home = GeoPoint(*_check_coordinates(path, "item 0 (Home)", home_wp.x, home_wp.y, home_wp.z))
    tps = []
    for seq in range(1, loader.count()):
        wp = loader.wp(seq)
        if wp.command not in TP_COMMANDS:
            continue
        where = f"item {seq}"
        lat, lon, alt = _check_coordinates(path, where, wp.x, wp.y, wp.z)
        tps.append(TargetPoint(lat, lon, _relative_alt(path, where, wp.frame, alt, home), f"TP {len(tps) + 1}"))
    return Mission(str(path), home, tuple(tps))


def _first_bad_line(text: str) -> str:
    """Locate the line mavwp rejected, so the error can name it (mavwp does not)."""
    for number, line in enumerate(text.splitlines()[1:], start=2):
        fields = line.split()
        if not fields or line.startswith("#"):
            continue
        try:
            if len(fields) != 12:
                raise ValueError
            [float(f) for f in fields]
        except ValueError:
            return f"line {number} (item {fields[0] if fields else '?'})"
    return "line 1"


def write_plan(path: str | Path, mission: Mission, *, return_home: bool = True, accept_m: float = 0.0) -> None:
    """Write a QGroundControl ``.plan`` visiting the TPs in order (then RTL when ``return_home``), each with the
    acceptance radius ``accept_m`` (NAV_WAYPOINT param 2; 0: the autopilot's own WP_RADIUS rule)."""
    items: list[dict[str, Any]] = []
    for n, tp in enumerate(mission.tps, start=1):
        items.append({
            "type": "SimpleItem", "autoContinue": True, "command": MAV.MAV_CMD_NAV_WAYPOINT,
            "doJumpId": n, "frame": MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            "params": [0, accept_m, 0, None, tp.lat_deg, tp.lon_deg, tp.alt_m],
            "Altitude": tp.alt_m, "AltitudeMode": 1, "AMSLAltAboveTerrain": None,
        })
    if return_home:
        items.append({"type": "SimpleItem", "autoContinue": True, "command": MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                      "doJumpId": len(items) + 1, "frame": MAV.MAV_FRAME_MISSION, "params": [0] * 7})
    doc = {
        "fileType": "Plan", "version": 1, "groundStation": "pathguard",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2, "firmwareType": MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, "vehicleType": MAV.MAV_TYPE_FIXED_WING,
            "cruiseSpeed": 10, "hoverSpeed": 5, "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m],
            "items": items,
        },
    }
    Path(path).write_text(json.dumps(doc, indent=4) + "\n", encoding="utf-8")


def write_waypoints(path: str | Path, mission: Mission, *, return_home: bool = True, accept_m: float = 0.0) -> None:
    """Write a QGC WPL 110 file (Mission Planner): Home at seq 0, then the TPs in order, each with the
    acceptance radius ``accept_m`` (as ``write_plan``)."""
    loader = mavwp.MAVWPLoader()

    def item(frame: int, command: int, lat: float, lon: float, alt: float, current: int = 0, p2: float = 0.0):
        return MAV.MAVLink_mission_item_message(0, 0, 0, frame, command, current, 1, 0, p2, 0, 0, lat, lon, alt)

    home = mission.home
    loader.add(item(MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_NAV_WAYPOINT, home.lat_deg, home.lon_deg, home.alt_m, 1))
    for tp in mission.tps:
        loader.add(item(MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_CMD_NAV_WAYPOINT, tp.lat_deg, tp.lon_deg, tp.alt_m,
                        p2=accept_m))
    if return_home:
        loader.add(item(MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0))
    loader.save(str(path))


def write_mission(path: str | Path, mission: Mission, *, return_home: bool = True) -> None:
    """Write by suffix: ``.plan`` or ``.waypoints``."""
    suffix = Path(path).suffix
    if suffix == ".plan":
        write_plan(path, mission, return_home=return_home)
    elif suffix == ".waypoints":
        write_waypoints(path, mission, return_home=return_home)
    else:
        raise ValueError(f"{path}: unknown mission format {suffix!r}, expected .plan or .waypoints")
