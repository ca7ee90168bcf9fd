"""WGS-84 geodesy: a local east-north-up (ENU) frame in metres around Home.

Exact ECEF-based conversions (no flat-earth approximation), vectorized over numpy arrays, so
round trips stay well under a centimetre at 10 km and beyond.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def geodetic_to_ecef(lat_deg, lon_deg, alt_m) -> np.ndarray:
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    x = (n + alt_m) * np.cos(lat) * np.cos(lon)
    y = (n + alt_m) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt_m) * np.sin(lat)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bowring's method with two refinements: sub-millimetre for any altitude a UAV flies."""
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    b = WGS84_A_M * (1.0 - WGS84_F)
    ep2 = (WGS84_A_M**2 - b**2) / b**2
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    theta = np.arctan2(z * WGS84_A_M, p * b)
    lat = np.arctan2(z + ep2 * b * np.sin(theta) ** 3, p - WGS84_E2 * WGS84_A_M * np.cos(theta) ** 3)
    for _ in range(2):
        n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
        alt = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    alt = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), alt


@dataclass(frozen=True)
class LocalFrame:
    """East-north-up metres around an origin (Home); altitudes are metres above the origin."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"origin out of range: lat {self.lat_deg}, lon {self.lon_deg}")

    # The origin's rotation and ECEF point are computed once: telemetry converts every position it gets.
    @cached_property
    def _rotation(self) -> np.ndarray:
        lat, lon = np.radians(self.lat_deg), np.radians(self.lon_deg)
        sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])

    @cached_property
    def _origin_ecef(self) -> np.ndarray:
        return geodetic_to_ecef(self.lat_deg, self.lon_deg, self.alt_m)

    @cached_property
    def _scalar(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return tuple(float(v) for v in self._origin_ecef), tuple(float(v) for v in self._rotation.ravel())

    def to_enu(self, lat_deg, lon_deg, alt_m=None) -> np.ndarray:
        """(…,3) ENU metres of geodetic points; ``alt_m`` absolute like the origin's (default: same)."""
        alt = self.alt_m if alt_m is None else alt_m
        if type(lat_deg) is float and type(lon_deg) is float and isinstance(alt, float | int):
            return np.array(self._one_to_enu(lat_deg, lon_deg, float(alt)))
        d = geodetic_to_ecef(lat_deg, lon_deg, alt) - self._origin_ecef
        return d @ self._rotation.T

    def _one_to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """One point in plain floats: numpy's per-call cost is most of the work for a single position."""
        (ox, oy, oz), r = self._scalar
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        sl, cl = math.sin(lat), math.cos(lat)
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * sl * sl)
        dx = (n + alt_m) * cl * math.cos(lon) - ox
        dy = (n + alt_m) * cl * math.sin(lon) - oy
        dz = (n * (1.0 - WGS84_E2) + alt_m) * sl - oz
        return (dx * r[0] + dy * r[1] + dz * r[2], dx * r[3] + dy * r[4] + dz * r[5],
                dx * r[6] + dy * r[7] + dz * r[8])

    def to_geodetic(self, enu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic (lat, lon, absolute alt) of (…,2) or (…,3) ENU points (up defaults to 0)."""
        enu = np.asarray(enu, dtype=float)
        if enu.shape[-1] == 2:
            enu = np.concatenate([enu, np.zeros((*enu.shape[:-1], 1))], axis=-1)
        xyz = enu @ self._rotation + self._origin_ecef
        return ecef_to_geodetic(xyz)

    def en(self, lat_deg, lon_deg) -> np.ndarray:
        """(…,2) east-north metres, projected onto the origin's tangent plane at its altitude."""
        return self.to_enu(lat_deg, lon_deg)[..., :2]


def distance_m(lat1, lon1, lat2, lon2) -> float:
    """Horizontal distance between two points (metres, through the first point's frame)."""
    e, n = LocalFrame(float(lat1), float(lon1)).en(lat2, lon2)
    return float(np.hypot(e, n))


def body_to_enu(azimuth_deg, elevation_deg, roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """(…,3) unit ENU vectors of body-frame directions (azimuth clockwise from the nose, elevation
    up) for an aircraft at the given attitude (aerospace Z-Y-X: yaw, pitch, roll)."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    body = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)], axis=-1)  # fwd, right, down
    if all(isinstance(v, float | int) for v in (roll_deg, pitch_deg, yaw_deg)):
        # one attitude (the simulated LIDAR's every batch): math, not numpy's per-call cost on scalars
        r, p, y = math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg)
        cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    else:
        r, p, y = np.radians(roll_deg), np.radians(pitch_deg), np.radians(yaw_deg)
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    body_to_ned = np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])
    ned = body @ body_to_ned.T
    return np.stack([ned[..., 1], ned[..., 0], -ned[..., 2]], axis=-1)
