"""`pathguard check-config`: validate a configuration file and print the effective settings."""

from __future__ import annotations

import argparse
import dataclasses

from pathguard.aircraft import Aircraft, SpeedPlan, speed_plan
from pathguard.commands import common
from pathguard.configuration import Config, load_config, render_config
from pathguard.decision.speed_governor import USABLE_RANGE

HELP = "validate a configuration file and print the effective configuration (exit 0) or errors (exit 2)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", nargs="?", default=None, metavar="PATH",
                   help="configuration file (default: --config, else config/pathguard.toml)")
    common.add_config(p)
    common.add_json(p)


def sensor_speed(cfg: Config) -> SpeedPlan:
    """What speed the LIDAR allows the ``[aircraft]``: the same plan start-up makes from the autopilot's values."""
    a = cfg.aircraft
    aircraft = Aircraft(bank_limit_deg=a.bank_limit_deg, airspeed_cruise_m_s=a.airspeed_m_s,
                        airspeed_min_m_s=min(a.airspeed_min_m_s, a.airspeed_m_s), airspeed_max_m_s=a.airspeed_m_s,
                        navl1_period_s=a.navl1_period_s, navl1_damping=a.navl1_damping)
    return speed_plan(aircraft, cfg.lidar.max_range_m * USABLE_RANGE, cfg.avoidance.safety_radius_m)


def main(args: argparse.Namespace) -> int:
    cfg = load_config(args.path or args.config)
    plan = sensor_speed(cfg)
    if args.json:
        common.print_json({"source": cfg.source,
                           **{f.name: dataclasses.asdict(getattr(cfg, f.name))
                              for f in dataclasses.fields(cfg) if f.name != "source"},
                           "speed_plan": plan.summary()})
    else:
        common.say(f"# effective configuration from {cfg.source}")
        common.say(f"# speed for this sensor ([aircraft], [lidar] max_range_m): {plan.describe()}")
        common.say(render_config(cfg).rstrip())
    return 0
