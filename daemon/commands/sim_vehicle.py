"""`pathguard sim-vehicle`: run the built-in simulated ArduPlane-like autopilot on its own."""

from __future__ import annotations

import argparse
import signal
import threading

from pathguard.commands import common
from pathguard.logs import get_logger

HELP = "run the built-in simulated ArduPlane-like autopilot on its own"
LOGS_TO_STDOUT = True


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mavlink", metavar="URL", default="udpout:127.0.0.1:14550",
                   help="pymavlink connection string: udpout:HOST:PORT (default udpout:127.0.0.1:14550, a GCS "
                        "listening there), udpin:HOST:PORT, tcpin:HOST:PORT (like SITL's 5760), tcp:HOST:PORT")
    p.add_argument("--scenario", metavar="FILE", default=None,
                   help="scenario file (Home, vehicle, wind); a bare name is looked up in config/scenarios/")
    p.add_argument("--speedup", metavar="K", type=float, default=1.0,
                   help="simulated time runs K times faster than wall time (default 1)")
    p.add_argument("--sysid", metavar="N", type=int, default=1, help="MAVLink system id (default 1)")
    p.add_argument("--warmup", metavar="S", type=float, default=2.0,
                   help="seconds before GPS/home are ready and arming is allowed (default 2)")
    p.add_argument("--seed", metavar="N", type=int, default=0, help="random seed (turbulence)")
    p.add_argument("--item-pacing-ms", metavar="MS", type=float, default=None,
                   help="simulated ms between mission-protocol answers (default 20: ArduPlane's 50 Hz loop; 0 = none)")


def main(args: argparse.Namespace) -> int:
    from pathguard.errors import InputError
    from pathguard.sim.autopilot import SimAutopilot
    from pathguard.sim.scenario import load_scenario
    from pathguard.sim.transport import parse_url

    log = get_logger("sim_vehicle")
    if args.speedup <= 0:
        raise InputError("--speedup", "", f"found {args.speedup!r}, expected a value > 0")
    if not 1 <= args.sysid <= 254:
        raise InputError("--sysid", "", f"found {args.sysid!r}, expected 1..254")
    try:
        parse_url(args.mavlink)
    except ValueError as exc:
        raise InputError("--mavlink", "", str(exc)) from None
    scenario = load_scenario(args.scenario) if args.scenario else None
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    pacing = {} if args.item_pacing_ms is None else {"item_pacing_s": max(0.0, args.item_pacing_ms) / 1000.0}
    sim = SimAutopilot(args.mavlink, scenario=scenario, speedup=args.speedup, sysid=args.sysid,
                       warmup_s=args.warmup, seed=args.seed, **pacing)
    try:
        sim.start()
    except OSError as exc:
        common.say(f"pathguard sim-vehicle: cannot open {args.mavlink}: {exc}")
        return 1
    log.info("sim_vehicle_ready", mavlink=args.mavlink, address=sim.local_address,
             scenario=scenario.name if scenario else None)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        sim.stop()
    return 0
