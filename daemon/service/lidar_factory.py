"""Build the configured driver: one place that knows every driver's constructor."""

from __future__ import annotations

import importlib
import importlib.util
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from pathguard.configuration import Config, LidarConfig
from pathguard.drivers.base import LidarDriver
from pathguard.drivers.pointing import PointingSchedule
from pathguard.errors import NotAvailableError

DRIVERS = ("tfmini", "sf45b", "lidarlite", "sim")
SIM_MODULE = "pathguard.sim.lidar"


def pointing_schedule(config: LidarConfig, t0: float = 0.0) -> PointingSchedule:
    return PointingSchedule(config.sectors, config.sweep_dwell_ms / 1000.0, t0=t0, aim_limit_deg=config.aim_limit_deg,
                            fan_deg=config.head_fan_deg)


def make_driver(config: LidarConfig, *, driver: str | None = None, port: str | None = None,
                baud: int | None = None, model: str = "tfmini-s", **extra: Any) -> LidarDriver:
    """The driver named by ``driver`` (default ``config.driver``), on ``port``/``baud``
    (default the config's). A single-beam sensor is pointed by the configured schedule."""
    name = driver or config.driver
    port = port or config.port
    baud = baud or config.baud
    if name == "tfmini":
        from pathguard.drivers.benewake import TFminiDriver

        return TFminiDriver(port, baud, model=model, rate_hz=config.rate_hz,  # type: ignore[arg-type]
                            schedule=pointing_schedule(config), **extra)
    if name == "sf45b":
        from pathguard.drivers.lightware import SF45BDriver

        return SF45BDriver(port, baud, rate_hz=config.rate_hz, **extra)
    if name == "lidarlite":
        from pathguard.drivers.lidarlite import LidarLiteDriver

        return LidarLiteDriver(config.i2c_bus, config.i2c_address, rate_hz=config.rate_hz,
                               max_range_m=config.max_range_m, schedule=pointing_schedule(config), **extra)
    if name == "sim":
        if importlib.util.find_spec(SIM_MODULE) is None:
            raise NotAvailableError("the simulated LIDAR (daemon/sim/lidar.py) is not in this build")
        module = importlib.import_module(SIM_MODULE)
        factory = getattr(module, "static_world_driver", None)
        if factory is None:
            raise NotAvailableError(f"{SIM_MODULE} has no static_world_driver(config) for a static world")
        return factory(config, **extra)
    raise NotAvailableError(f"unknown LIDAR driver {name!r}, expected one of {', '.join(DRIVERS)}")


def with_pose_telemetry(cfg: Config) -> Config:
    """``cfg`` asking the autopilot for the telemetry rate the simulated LIDAR's pose needs
    (``[lidar] driver = "sim"``; unchanged otherwise): apply before the link connects."""
    from pathguard.sim.telemetry_pose import POSE_STREAM_HZ

    if cfg.lidar.driver != "sim" or cfg.autopilot.stream_rate_hz >= POSE_STREAM_HZ:
        return cfg
    return replace(cfg, autopilot=replace(cfg.autopilot, stream_rate_hz=POSE_STREAM_HZ))


def make_lidar(cfg: Config, vehicle_state: Callable[[], Any], reading_clock: Callable[[], float] = time.monotonic,
               *, speedup: float | Callable[[], float] = 1.0, seed: int = 0) -> LidarDriver:
    """The LIDAR a daemon flies with against an external autopilot (what `pathguard run` builds).

    Hardware drivers as configured. ``driver = "sim"``: the simulated LIDAR over the scenario
    ``[lidar] world`` (resolved like every path in the config; no world: nothing to see), placed
    at the autopilot's Home and seen from the telemetry pose (``vehicle_state()`` returns the
    link's latest ``VehicleState``, or None before the link is up), latency-compensated. Readings
    are stamped by ``reading_clock``; ``speedup`` is the autopilot's time per wall second (or a
    callable measuring it).
    """
    if cfg.lidar.driver != "sim":
        return make_driver(cfg.lidar)
    from pathguard.sim.home_world import HomeWorld
    from pathguard.sim.lidar import SimLidar
    from pathguard.sim.scenario import Scenario, load_scenario
    from pathguard.sim.telemetry_pose import TelemetryPose

    scenario = load_scenario(cfg.resolve(cfg.lidar.world)) if cfg.lidar.world else Scenario()

    def home() -> Any:
        state = vehicle_state()
        return state.home if state is not None else None

    world = HomeWorld(scenario, home)
    pose = TelemetryPose(vehicle_state, speedup=speedup)
    spec = scenario.lidar
    return SimLidar(world, pose, cfg.lidar, noise_m=spec.noise_m, dropout_p=spec.dropout_p, seed=seed,
                    clock=reading_clock)
