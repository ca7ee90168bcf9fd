"""Shared fixtures."""

from __future__ import annotations

import asyncio
import signal
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.hookimpl(hookwrapper=True)
def pytest_timeout_set_timer(item, settings):
    """A test that times out inside an event loop also prints every task's stack: the threads'
    stacks pytest-timeout prints show only the loop waiting in its selector."""
    yield
    if settings.method != "signal":
        return
    timed_out = signal.getsignal(signal.SIGALRM)
    if not callable(timed_out):
        return

    def dump_tasks_then_fail(signum, frame):
        __tracebackhide__ = True
        loop = asyncio._get_running_loop()
        if loop is not None:
            tasks = asyncio.all_tasks(loop)
            sys.stderr.write(f"\n+++ {len(tasks)} asyncio tasks at the timeout +++\n")
            for task in tasks:
                task.print_stack(limit=8, file=sys.stderr)
        timed_out(signum, frame)

    signal.signal(signal.SIGALRM, dump_tasks_then_fail)


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture(autouse=True)
def _default_logging():
    """Each test starts and ends with structlog's defaults: a test that configures logging onto a
    captured stream must not leave the next test writing to it once it is closed."""
    import structlog

    from pathguard import logs

    structlog.reset_defaults()
    logs._queued = False  # a test that queued its logs (as the CLI does) must not queue the next one's
    yield
    structlog.reset_defaults()
    logs._queued = False


@pytest.fixture(scope="session")
def sitl_binary() -> Path:
    """The ArduPlane SITL binary (PATHGUARD_SITL_BIN or ../shared/sitl/arduplane); skips with the reason if none."""
    from pathguard.sim.sitl import find_sitl_binary

    binary, why = find_sitl_binary()
    if binary is None:
        pytest.skip(why)
    return binary


# survey100's polyline tour (Eq. 1) as SITL's plane flew it at 22 m/s, from its first TP to its last
SURVEY_POLYLINE_FLOWN_M = 11355.0


@pytest.fixture
def tour_planned_for_its_flight():
    """Checks a flight of survey100 at 22 m/s planned for its flight (the same on both simulators): every TP
    taken once and Home, the TPs at the wider acceptance radius, flown within 5 % of its prediction and at
    least 20 % shorter than the polyline tour was, and no more TPs left outside the mission's acceptance
    radius of the track than the polyline tour's prediction leaves."""
    def check(summary: dict, h, bound: str = "flown_first_to_last_tp_m") -> None:
        assert (True, 0, True) == (summary["completed"], summary["collisions"], summary["home_reached"])
        assert 100 == len(summary["tps_visited"]) == len(set(summary["tps_visited"]))
        plan = h.of_kind("plan")[0]
        assert plan["flown_moves"] > 0 and plan["accept_m"] == 30.0, plan
        predicted = summary["predicted"]
        assert abs(predicted["difference_pct"]) <= 5.0, predicted
        assert predicted[bound] <= 0.8 * SURVEY_POLYLINE_FLOWN_M, predicted
        polyline = h.polyline_tour_flights()
        assert predicted["flown_first_to_last_tp_m"] < min(length for length, _ in polyline)
        assert summary["tps_outside_acceptance"] <= min(outside for _, outside in polyline), (summary, polyline)

    return check
