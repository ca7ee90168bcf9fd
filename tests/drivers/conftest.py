"""Pseudo-terminal fixtures: a real pty whose master side a vendor emulator drives."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator

import pytest

from pathguard.sim.emulators import Pty


@pytest.fixture
def pty() -> Iterator[Pty]:
    p = Pty.open()
    yield p
    p.close()


async def _wait_for(condition: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Poll ``condition`` on the loop until it holds or ``timeout_s`` passes."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        await asyncio.sleep(0.01)
    return condition()


@pytest.fixture
def wait_for() -> Callable[..., object]:
    return _wait_for
