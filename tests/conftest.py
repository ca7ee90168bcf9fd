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
