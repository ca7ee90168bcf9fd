"""The autopilot's clock as the link hears it (``GLOBAL_POSITION_INT.time_boot_ms``), and how fast it
runs against wall time: a simulator (the built-in one, SITL) may run it many times faster, and
`pathguard run` is not told by how much. Its simulated LIDAR carries poses and its fault
injection counts delays at the rate measured here.
"""

from __future__ import annotations

import asyncio
import collections
import time
from collections.abc import Callable

CLOCK_POLL_S = 0.02
RATE_WINDOW = 100  # autopilot clock samples the rate is measured over (4 s of 25 Hz telemetry)


class AutopilotClock:
    """The autopilot's clock as the link hears it, and how fast it runs against wall time."""

    def __init__(self, sample: Callable[[], tuple[float, float] | None]) -> None:
        self._sample = sample
        self._seen: collections.deque[tuple[float, float]] = collections.deque(maxlen=RATE_WINDOW)

    def now_s(self) -> float | None:
        """Autopilot seconds now (the last sample carried on at the measured rate), None before telemetry."""
        sample = self._sample()
        if sample is None:
            return None
        if not self._seen or self._seen[-1] != sample:
            if self._seen and sample[1] < self._seen[-1][1]:
                self._seen.clear()  # the autopilot restarted: its clock began again
            self._seen.append(sample)
        wall, boot = sample
        return boot + (time.monotonic() - wall) * self.rate()

    def rate_now(self) -> float:
        """``rate()`` with the latest sample taken in first."""
        self.now_s()
        return self.rate()

    def rate(self) -> float:
        """Autopilot seconds per wall second over the last samples (1 until there is a span to measure)."""
        if len(self._seen) < 2 or self._seen[-1][0] - self._seen[0][0] < 0.5:
            return 1.0
        (w0, b0), (w1, b1) = self._seen[0], self._seen[-1]
        return max(1e-3, (b1 - b0) / (w1 - w0))

    async def wait_until(self, t_s: float) -> None:
        while (now := self.now_s()) is None or now < t_s:
            await asyncio.sleep(CLOCK_POLL_S)
