"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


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
