"""ArduPlane facts the link and the simulator share."""

from __future__ import annotations

from enum import IntEnum

# TKOFF_OPTIONS bit 0: with an airspeed sensor, TECS flies NAV_TAKEOFF's climb above TKOFF_LVL_ALT between its
# throttle limits at the airspeed asked, not at full throttle (Plane::takeoff_calc_throttle)
TKOFF_THROTTLE_RANGE = 1


class PlaneMode(IntEnum):
    """ArduPlane flight modes (HEARTBEAT custom_mode)."""

    MANUAL = 0
    CIRCLE = 1
    STABILIZE = 2
    TRAINING = 3
    ACRO = 4
    FBWA = 5
    FBWB = 6
    CRUISE = 7
    AUTOTUNE = 8
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    GUIDED = 15
