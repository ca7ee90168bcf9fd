"""Surface deflections (the paper's decision table) as RC_CHANNELS_OVERRIDE PWM values.

A deflection is a stick position: full limit = full stick (aileron +-40 deg, elevator +-30, rudder
+-30 -> 1000..2000 us around the channel's trim). ArduPilot applies RCn_REVERSED to overrides as
to radio input, so the stick conventions hold: aileron + rolls right (higher PWM), rudder + yaws
right, elevator - (= up) pitches up (lower PWM on ArduPilot's pitch channel), throttle 0..100 %
(absolute; Table 1's throttle is a change, made absolute from the throttle the autopilot reports).
Channels come from RCMAP_ROLL/PITCH/YAW/THROTTLE. Every other channel is sent as 65535 ("leave"),
so the mode channel is never touched; release sends 0 ("back to the radio") on the channels we held.
"""

from __future__ import annotations

from dataclasses import dataclass

AILERON_LIMIT_DEG = 40.0
ELEVATOR_LIMIT_DEG = 30.0
RUDDER_LIMIT_DEG = 30.0
PWM_MIN_US = 1000
PWM_MAX_US = 2000
PWM_TRIM_US = 1500
LEAVE = 65535  # RC_CHANNELS_OVERRIDE chan1..8: ignore this field
RELEASE = 0  # chan1..8: give the channel back to the radio
CHANNELS = 18


@dataclass(frozen=True)
class SurfaceCommand:
    """Deflections in degrees (None: leave that surface to the autopilot) and throttle in percent."""

    aileron_deg: float | None = None
    elevator_deg: float | None = None
    rudder_deg: float | None = None
    throttle_pct: float | None = None


@dataclass(frozen=True)
class RcMap:
    """1-based RC input channels (ArduPlane defaults: roll 1, pitch 2, throttle 3, yaw 4)."""

    roll: int = 1
    pitch: int = 2
    throttle: int = 3
    yaw: int = 4

    def __post_init__(self) -> None:
        chans = (self.roll, self.pitch, self.throttle, self.yaw)
        if any(not 1 <= c <= 8 for c in chans) or len(set(chans)) != 4:
            raise ValueError(f"RCMAP channels must be four distinct channels 1..8, found {chans}")


TRIM_THROTTLE_PCT = 45.0  # ArduPlane's TRIM_THROTTLE default: the cruise throttle when none is reported


def throttle_after_change(change_pct: float, now_pct: float | None) -> float | None:
    """Absolute throttle for Table 1's change (+5/+10/+20 %) on top of the throttle flown now; no
    change leaves the throttle to the autopilot (None)."""
    if change_pct == 0.0:
        return None
    base = now_pct if now_pct is not None and 0.0 <= now_pct <= 100.0 else TRIM_THROTTLE_PCT
    return max(0.0, min(100.0, base + change_pct))


def _stick(deg: float, limit: float) -> int:
    frac = max(-1.0, min(1.0, deg / limit))
    return round(PWM_TRIM_US + frac * (PWM_MAX_US - PWM_TRIM_US))


def command_pwm(cmd: SurfaceCommand, rcmap: RcMap) -> dict[int, int]:
    """{1-based channel: PWM} for the surfaces the command sets."""
    out: dict[int, int] = {}
    if cmd.aileron_deg is not None:
        out[rcmap.roll] = _stick(cmd.aileron_deg, AILERON_LIMIT_DEG)
    if cmd.elevator_deg is not None:
        out[rcmap.pitch] = _stick(cmd.elevator_deg, ELEVATOR_LIMIT_DEG)
    if cmd.rudder_deg is not None:
        out[rcmap.yaw] = _stick(cmd.rudder_deg, RUDDER_LIMIT_DEG)
    if cmd.throttle_pct is not None:
        pct = max(0.0, min(100.0, cmd.throttle_pct))
        out[rcmap.throttle] = round(PWM_MIN_US + pct / 100.0 * (PWM_MAX_US - PWM_MIN_US))
    return out


def override_channels(pwm: dict[int, int]) -> list[int]:
    """The 18 chanN_raw fields: PWM where set, 65535 on chan1..8 otherwise, 0 ("ignore") on 9..18."""
    raw = [LEAVE] * 8 + [0] * (CHANNELS - 8)
    for ch, value in pwm.items():
        raw[ch - 1] = value
    return raw


def release_channels(channels: set[int] | frozenset[int]) -> list[int]:
    """Fields that hand ``channels`` back to the radio and leave all others alone."""
    raw = [LEAVE] * 8 + [0] * (CHANNELS - 8)
    for ch in channels:
        raw[ch - 1] = RELEASE
    return raw
