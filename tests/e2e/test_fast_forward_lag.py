"""A fast-forwarded flight reports how far its event loop fell behind, in wall and in simulated time."""

from __future__ import annotations

import asyncio
import time

from pathguard.aircraft import REACTION_S
from pathguard.service.sim_flight import SIM_LAG_BUDGET_S, SimFlight
from pathguard.testing import SimHarness


def test_the_lag_budget_is_half_the_reaction_time():
    assert SIM_LAG_BUDGET_S == REACTION_S / 2


def test_loop_lag_is_reported_in_simulated_time_against_the_budget():
    flight = SimFlight("no_obstacle", speedup=20.0)
    assert {"n": 0, "p50": None, "p99": None, "max": None, "p99_sim": None,
            "fast_forward_ok": None} == flight._loop_lag_ms()
    flight.loop_lag.samples = [(float(i), 0.001) for i in range(99)] + [(99.0, 0.5)]
    lag = flight._loop_lag_ms()
    # p99 of 99 lags of 1 ms and one of 500 ms lies between them (numpy's linear interpolation: 5.99 ms)
    assert (100, 1.0, 5.99, 500.0, 119.8, False) == (lag["n"], lag["p50"], lag["p99"], lag["max"], lag["p99_sim"],
                                                     lag["fast_forward_ok"])
    flight.loop_lag.samples = [(float(i), 0.004) for i in range(100)]  # 4 ms x 20 = 80 ms: within 100 ms
    assert (80.0, True) == (flight._loop_lag_ms()["p99_sim"], flight._loop_lag_ms()["fast_forward_ok"])


async def _block_the_loop(every_s: float, for_s: float) -> None:
    while True:
        await asyncio.sleep(every_s)
        time.sleep(for_s)  # on purpose: what a loaded machine or a blocking call does to the loop


async def test_a_flight_whose_loop_is_blocked_says_its_fast_forward_lagged(tmp_path):
    """The same flight, with and without a task that holds the loop 30 ms in every 60 ms: only the blocked
    one exceeds the budget (30 ms x 10 = 300 ms of simulated time against 100 ms)."""
    results = []
    for blocked in (False, True):
        async with SimHarness("no_obstacle", speedup=10.0, out_dir=tmp_path / str(blocked)) as h:
            blocker = asyncio.create_task(_block_the_loop(0.06, 0.03)) if blocked else None
            try:
                await h.wait_for("mission_started", timeout=60.0)
                await asyncio.sleep(3.0)
            finally:
                if blocker is not None:
                    blocker.cancel()
            lag = h.summary()["loop_lag_ms"]
        results.append(lag)
    calm, blocked_lag = results
    assert calm["n"] > 100 and calm["fast_forward_ok"] is True, calm
    assert blocked_lag["fast_forward_ok"] is False and blocked_lag["p99"] >= 25.0, blocked_lag
    assert abs(blocked_lag["p99_sim"] - blocked_lag["p99"] * 10.0) <= 0.1


def test_a_lidar_failsafe_nobody_injected_is_a_rig_that_fell_behind():
    """The simulated LIDAR starved (200 simulated ms of staleness are 8 wall ms at 25x): the flight is not the
    daemon's, so it is flown again slower. The failsafe of an injected LIDAR outage is the flight's own; one
    more (a rehearsal's `lidar_stale` flapped in and out of it 4 times) is the rig's."""
    from pathguard.report.events import EventLog

    for scenario, failsafes, behind in (("no_obstacle", 1, True), ("faults/lidar_stale", 1, False),
                                        ("faults/lidar_stale", 2, True)):
        flight = SimFlight(scenario, speedup=25.0)
        flight.loop_lag.samples = [(float(i), 0.001) for i in range(100)]  # the loop itself kept up
        flight.events = EventLog()
        assert (False, True) == (flight._loop_lag_ms()["lidar_fell_behind"], flight._loop_lag_ms()["fast_forward_ok"])
        for _ in range(failsafes):
            flight.events.emit("failsafe", cause="lidar_unhealthy", action="continue_raised", connected=True)
        lag = flight._loop_lag_ms()
        assert (behind, not behind) == (lag["lidar_fell_behind"], lag["fast_forward_ok"]), (scenario, failsafes)
