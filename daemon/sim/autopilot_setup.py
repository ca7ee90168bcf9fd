"""A scenario's aircraft and wind set on an external autopilot, so a scenario means the same everywhere.

``pathguard sim --autopilot`` flies a scenario against ArduPlane SITL (or ``pathguard sim-vehicle``):
before the mission, the scenario's ``[vehicle]`` goes to the autopilot as ArduPlane parameters and, on
SITL, its ``[wind]`` as SIM_WIND_*. Every value is read back; what could not be set is named. The
aircraft's heading on the ground is checked against the scenario's takeoff heading, since ArduPlane's
NAV_TAKEOFF climbs straight along the heading the aircraft stands at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pathguard.logs import get_logger

log = get_logger("sim.autopilot_setup")

HEADING_TOLERANCE_DEG = 10.0
SITL_MARKER_PARAM = "SIM_SPEEDUP"  # only ArduPilot's SITL has SIM_* parameters
VALUE_TOLERANCE = 0.01  # integer parameters round (WP_RADIUS 15.4 -> 15)


@dataclass
class SetupReport:
    """What was set on the autopilot (read back), what was not and why, and the heading check."""

    sitl: bool
    set: dict[str, float] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    heading_deg: float | None = None
    scenario_heading_deg: float | None = None

    @property
    def heading_error_deg(self) -> float | None:
        if self.heading_deg is None or self.scenario_heading_deg is None:
            return None
        return abs((self.heading_deg - self.scenario_heading_deg + 180.0) % 360.0 - 180.0)

    @property
    def heading_ok(self) -> bool:
        err = self.heading_error_deg
        return err is None or err <= HEADING_TOLERANCE_DEG

    def summary(self) -> dict[str, Any]:
        err = self.heading_error_deg
        return {"sitl": self.sitl, "set": self.set, "failed": self.failed,
                "heading_deg": None if self.heading_deg is None else round(self.heading_deg, 1),
                "scenario_heading_deg": None if self.scenario_heading_deg is None else round(
                    self.scenario_heading_deg, 1),
                "heading_error_deg": None if err is None else round(err, 1), "heading_ok": self.heading_ok}


def wanted_params(scenario: Any, *, aircraft: bool, sitl: bool) -> dict[str, float]:
    """The parameters a scenario asks of the autopilot: its aircraft (unless ``aircraft`` is False) and,
    on SITL, its wind."""
    out: dict[str, float] = dict(scenario.vehicle.param_overrides()) if aircraft else {}
    if sitl:
        out.update(scenario.wind.sitl_params())
    return out


async def apply_scenario(vehicle: Any, scenario: Any, *, aircraft: bool = True) -> SetupReport:
    """Set the scenario's parameters on ``vehicle``, read each back, and check the heading on the ground."""
    sitl = await vehicle.read_param(SITL_MARKER_PARAM, 1.0) is not None
    report = SetupReport(sitl=sitl)
    if not sitl and (scenario.wind.speed_m_s > 0 or scenario.wind.turbulence_m_s > 0):
        report.failed["wind"] = "the autopilot is not ArduPilot SITL (no SIM_* parameters): it flies in its own air"
    for name, value in wanted_params(scenario, aircraft=aircraft, sitl=sitl).items():
        got = await vehicle.set_param(name, value)
        if got is None:
            report.failed[name] = "no answer to PARAM_SET (the autopilot does not know this name)"
        elif abs(got - value) > VALUE_TOLERANCE * max(1.0, abs(value)) and abs(got - round(value)) > 1e-6:
            report.failed[name] = f"asked for {value:g}, the autopilot holds {got:g}"
        else:
            report.set[name] = round(float(got), 3)
    state = vehicle.state
    if not state.armed and math.isfinite(state.yaw_deg):
        report.heading_deg = state.yaw_deg % 360.0
        report.scenario_heading_deg = scenario.initial_heading_deg()
    if report.failed:
        log.warning("autopilot_params_not_set", failed=report.failed)
    if not report.heading_ok:
        log.warning("heading_mismatch", heading_deg=round(report.heading_deg, 1),
                    scenario_heading_deg=round(report.scenario_heading_deg, 1),
                    effect="NAV_TAKEOFF climbs along the aircraft's heading: the first leg is not the scenario's",
                    fix=f"start SITL with --home LAT,LON,ALT,{report.scenario_heading_deg:.1f}")
    log.info("autopilot_prepared", **report.summary())
    return report
