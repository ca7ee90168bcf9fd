"""One exception in the decision task's state handling is reported and the flight goes on."""

from __future__ import annotations

from pathguard.testing import SimHarness


async def test_an_exception_on_one_vehicle_state_is_reported_and_the_flight_completes(tmp_path):
    async with SimHarness("no_obstacle", speedup=25.0, out_dir=tmp_path) as h:
        await h.wait_for("mission_started", timeout=60.0)
        progress = h.daemon.decision.progress
        check_home = progress.check_home
        failures = []

        def fails_once(s):
            if not failures:
                failures.append(s)
                raise RuntimeError("broken on purpose")
            return check_home(s)

        progress.check_home = fails_once
        error = await h.wait_for("error", timeout=10.0)
        assert ("on_state", "broken on purpose") == (error["where"], error["error"])
        assert await h.finished(timeout=120.0)
        summary = h.summary()
    assert (True, 0, True) == (summary["completed"], summary["collisions"], summary["home_reached"])
    assert 1 == len(failures) == len(h.of_kind("error"))


async def test_a_decision_loop_that_swallowed_its_cancellation_still_ends():
    """Python 3.11's wait_for returns its result, and drops the cancellation, when both land together: the
    loops check that their task is being cancelled after each round, so the daemon's stop cannot hang."""
    import asyncio
    import contextlib

    import pytest

    from pathguard.decision.task import DecisionTask

    async def loop() -> None:
        while True:
            with contextlib.suppress(asyncio.CancelledError):  # swallowed, as that wait_for does
                await asyncio.sleep(10.0)
            DecisionTask._still_wanted()

    task = asyncio.create_task(loop())
    await asyncio.sleep(0)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await asyncio.wait_for(task, 2.0)
