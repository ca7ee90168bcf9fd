"""The async test harness: one scenario, the simulator and the daemon, events to await."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from pathguard.configuration import Config
from pathguard.service.sim_flight import SLOWEST_SPEEDUP, SimFlight, until_honest
from pathguard.sim.scenario import Scenario


class SimHarness:
    """``async with SimHarness(scenario, speedup=K) as h``; ``await h.wait_for(kind)``, ``h.summary()``.

    ``scenario`` is a path, a shipped name ("figure6") or a ``Scenario``; ``out_dir``, when given,
    receives events.jsonl, and ``write_report()`` adds summary.json and route.png. With
    ``autopilot_url`` (e.g. an ``ArduPlaneSitl``'s ``url``) that autopilot flies instead of the built-in one.
    """

    def __init__(self, scenario: str | Path | Scenario, *, speedup: float = 25.0, out_dir: str | Path | None = None,
                 config: Config | None = None, seed: int = 0, autopilot_url: str | None = None,
                 scenario_aircraft: bool = True) -> None:
        self.flight = SimFlight(scenario, out_dir=out_dir, speedup=speedup, config=config, seed=seed,
                                autopilot_url=autopilot_url, scenario_aircraft=scenario_aircraft)

    async def __aenter__(self) -> SimHarness:
        await self.flight.__aenter__()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.flight.close()

    @property
    def sim(self) -> Any:
        """The simulated autopilot (truth, fault hooks)."""
        return self.flight.sim

    @property
    def daemon(self) -> Any:
        return self.flight.daemon

    @property
    def events(self) -> list[dict[str, Any]]:
        return self.flight.events.events

    def of_kind(self, kind: str) -> list[dict[str, Any]]:
        return self.flight.events.of_kind(kind)

    async def wait_for(self, kind: str, timeout: float = 60.0,
                       predicate: Callable[[dict[str, Any]], bool] | None = None) -> dict[str, Any]:
        """The first event of ``kind`` (already seen or still to come); TimeoutError after ``timeout`` s."""
        return await self.flight.events.wait_for(kind, timeout, predicate)

    async def finished(self, timeout: float | None = None) -> bool:
        """Wait for the mission to complete (True) or the daemon to stop or the timeout (False)."""
        return await self.flight.finished(timeout)

    def summary(self) -> dict[str, Any]:
        return self.flight.summary()

    def write_report(self, out_dir: str | Path | None = None) -> dict[str, Any]:
        return self.flight.write_report(out_dir)

    def polyline_tour_flights(self, seed: int = 1) -> list[tuple[float, int]]:
        """The SGA's polyline tour (Eq. 1) of this flight's TPs, either way round, flown by the planner's
        prediction at the mission's acceptance radius: the metres from its first TP taken to its last, and the
        TPs its track leaves outside that radius. What a tour planned for its flight is to beat."""
        import numpy as np

        from pathguard.planning import plan_route
        from pathguard.planning.flown import predict_flown, predicted_m

        d, radius = self.daemon.decision, self.daemon.cfg.mission.acceptance_radius_m
        xy = np.vstack([np.zeros((1, 2)), d.tps_xy])
        order = plan_route(xy, algorithm="sga", seed=seed).order
        flights = []
        for way in (order[1:], order[:0:-1]):
            f = predict_flown(np.vstack([xy[[0, *way]], np.zeros((1, 2))]), radius, d.flying, track_every_s=0.1)
            flights.append((predicted_m(f, 1, len(way)), f.outside(d.tps_xy, radius)))
        return flights


async def fly_honestly(scenario: str | Path | Scenario, out_dir: str | Path, *, speedup: float = 25.0,
                       timeout_s: float = 120.0, config: Config | None = None, slowest: float = SLOWEST_SPEEDUP,
                       keep: Callable[[SimHarness], None] | None = None) -> tuple[dict[str, Any], SimHarness]:
    """Fly ``scenario`` to its end at ``speedup``, and again at half the speedup while its event loop fell
    behind the simulated clock (``loop_lag_ms.fast_forward_ok``), down to ``slowest`` (``speedup``: flown once):
    on a loaded machine a flight fast-forwarded dishonestly reacts late in simulated time. Gives the report
    (``write_report``; each try in ``out_dir/x<speedup>``) and the harness of the flight that stands; ``keep(h)``
    runs before it closes (to read the simulator's own state). ``timeout_s``: wall seconds at ``speedup``,
    scaled for the slower tries."""
    async def fly_at(rung: float) -> tuple[dict[str, Any], SimHarness]:
        async with SimHarness(scenario, speedup=rung, out_dir=Path(out_dir) / f"x{rung:g}", config=config) as h:
            if not await h.finished(timeout=timeout_s * speedup / rung):
                raise TimeoutError(f"{scenario}: not finished in {timeout_s * speedup / rung:.0f} s at {rung:g}x")
            summary = h.write_report()
            if keep is not None:
                keep(h)
        return summary, h

    return (await until_honest(fly_at, lambda flight: flight[0], speedup, slowest))[-1]
