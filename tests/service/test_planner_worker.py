"""The planner worker process: results, epochs, death and hangs."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from pathguard.planning.worker import PlanJob, PlannerWorker, WorkerUnavailable


def job(epoch: int, n: int = 30, deadline_s: float = 0.2, **kw) -> PlanJob:
    rng = np.random.default_rng(epoch)
    pts = [(0.0, 0.0), *map(tuple, rng.uniform(-500, 500, (n, 2)).tolist()), (0.0, -50.0)]
    return PlanJob(epoch=epoch, points=pts, start=0, end=len(pts) - 1, obstacles=[], deadline_s=deadline_s,
                   seed=1, **kw)


async def test_worker_plans_an_open_path_in_another_process():
    """The worker answers a job with a valid open path from start to end, in a separate process."""
    import os

    async with PlannerWorker(margin_s=2.0) as worker:
        assert worker.pid != os.getpid()
        j = job(1)
        result = await worker.plan(j)
    assert result.ok and 1 == result.epoch
    assert 0 == result.order[0] and len(j.points) - 1 == result.order[-1]
    assert sorted(result.order) == list(range(len(j.points)))


async def test_superseded_job_stops_early():
    """A newer epoch makes the running job stop at its next cancel check, long before its deadline."""
    async with PlannerWorker(margin_s=2.0) as worker:
        task = asyncio.create_task(worker.plan(job(1, n=200, deadline_s=20.0)))
        await asyncio.sleep(0.5)
        worker.supersede(2)
        result = await asyncio.wait_for(task, 10.0)
    assert result.ms < 5000.0


async def test_killed_worker_is_restarted_and_next_job_succeeds():
    """A worker killed mid-job raises WorkerUnavailable, is restarted, and plans the next job."""
    async with PlannerWorker(margin_s=2.0) as worker:
        first_pid = worker.pid
        task = asyncio.create_task(worker.plan(job(1, n=200, deadline_s=5.0)))
        await asyncio.sleep(0.3)
        worker.kill()
        with pytest.raises(WorkerUnavailable, match="died"):
            await asyncio.wait_for(task, 15.0)
        assert 1 == worker.restarts and first_pid != worker.pid
        assert (await worker.plan(job(2))).ok


async def test_hung_worker_is_killed_after_deadline_and_margin():
    """A worker silent past deadline + margin is replaced; the next job succeeds."""
    async with PlannerWorker(margin_s=0.3) as worker:
        with pytest.raises(WorkerUnavailable, match="hung"):
            await worker.plan(job(1, deadline_s=0.1, hang_s=30.0))
        assert 1 == worker.restarts
        assert (await worker.plan(job(2))).ok


async def test_a_hang_before_a_long_flight_check_is_told_at_the_planners_deadline_not_the_checks_cap():
    """A job with a flight check capped at 60 s: the worker silent in its planning is taken for hung at
    deadline + margin, not after the check's cap (a hang was told 4 s late once the cap was 3 s)."""
    import time

    from pathguard.planning.flown import FlyingModel
    from pathguard.planning.flyable import RouteCheck

    mast, start = (0.0, 0.0, 12.0), (-40.0, -80.0)
    points = [(19.2, -24.3), (-620.0, 678.0)]
    heading = float(np.arctan2(points[0][1] - start[1], points[0][0] - start[0]))
    check = RouteCheck(FlyingModel(10.0, 45.0, 15.0, 0.75), 15.0, 15.0, start_xy=start, start_heading_rad=heading,
                       budget_s=60.0)
    keep_out = [(0.0, 0.0, float(np.hypot(*points[0])) - 1.0)]
    checked = {"points": points, "start": 0, "end": 1, "obstacles": keep_out, "algorithm": "nn", "check": check,
               "bodies": [mast], "deadline_s": 0.01}
    async with PlannerWorker(margin_s=0.3) as worker:
        t0 = time.monotonic()
        with pytest.raises(WorkerUnavailable, match="hung"):
            await worker.plan(PlanJob(epoch=1, hang_s=30.0, **checked))
        assert time.monotonic() - t0 < 30.0  # told long before its 30 s hang ends, or the check's cap
        result = await worker.plan(PlanJob(epoch=2, **checked))
    assert result.ok and result.guides >= 1 and 1 == worker.restarts


@pytest.mark.parametrize("cancel_after_s", [0.0, 0.1])
async def test_a_caller_cancelled_while_a_hung_worker_restarts_gets_a_started_worker(cancel_after_s):
    """The hung job's caller is superseded while the replacement starts (a newer obstacle): the restart
    still finishes before the cancellation comes through, so no process is left unowned and no hello is
    left for the next job; the failure is kept for the caller to tell."""
    import multiprocessing as mp
    import time

    from structlog.testing import capture_logs

    async with PlannerWorker(margin_s=0.2) as worker:
        first_pid = worker.pid
        with capture_logs() as logs:
            hung = asyncio.create_task(worker.plan(job(1, n=10, deadline_s=0.1, hang_s=30.0)))
            t0 = time.monotonic()
            while 0 == worker.restarts and worker.pid == first_pid and time.monotonic() - t0 < 10.0:
                await asyncio.sleep(0.005)  # the restart has begun: the hung process is being stopped
            await asyncio.sleep(cancel_after_s)
            hung.cancel()
            with pytest.raises(asyncio.CancelledError):
                await hung
            started = [e for e in logs if e["event"] == "worker_started"]
        assert 1 == worker.restarts and 1 == len(started)
        assert worker.pid not in (None, first_pid) and started[0]["pid"] == worker.pid
        assert [worker.pid] == [p.pid for p in mp.active_children() if p.name == "pathguard-planner"]
        assert "planner worker hung on epoch 1" == worker.last_failure
        result = await worker.plan(job(2, n=10, deadline_s=0.1))
    assert result.ok and 2 == result.epoch and 1 == worker.restarts


async def test_worker_reports_planner_errors():
    """A job the planner rejects comes back as an error result, not a dead worker."""
    async with PlannerWorker(margin_s=2.0) as worker:
        bad = PlanJob(epoch=3, points=[(0.0, 0.0), (float("nan"), 1.0), (1.0, 1.0)], start=0, end=2,
                      obstacles=[], deadline_s=0.1)
        result = await worker.plan(bad)
    assert (False, 3) == (result.ok, result.epoch)
    assert "finite" in result.error
    assert 0 == worker.restarts


async def test_worker_runs_niced_below_the_daemon():
    """Planning is background work: the worker's niceness is the daemon's plus WORKER_NICE."""
    import os

    from pathguard.planning.worker import WORKER_NICE

    async with PlannerWorker(margin_s=2.0) as worker:
        assert min(19, os.getpriority(os.PRIO_PROCESS, 0) + WORKER_NICE) == os.getpriority(
            os.PRIO_PROCESS, worker.pid)


async def test_a_slow_answer_is_waited_for_and_a_cancelled_one_comes_at_once():
    """slow_s holds the answer (no restart: the worker still answers past deadline + margin); a
    caller that moves on cancels it, and the next job is answered without waiting for the first."""
    import time

    async with PlannerWorker(margin_s=0.2) as worker:
        t0 = time.monotonic()
        result = await worker.plan(job(1, n=10, deadline_s=0.1, slow_s=1.0))
        assert result.ok and time.monotonic() - t0 >= 1.0
        assert 0 == worker.restarts
        slow = asyncio.create_task(worker.plan(job(2, n=10, deadline_s=0.1, slow_s=30.0)))
        await asyncio.sleep(0.3)
        slow.cancel()
        with pytest.raises(asyncio.CancelledError):
            await slow
        t1 = time.monotonic()
        result = await worker.plan(job(3, n=10, deadline_s=0.1))
    assert result.ok and 3 == result.epoch and time.monotonic() - t1 < 2.0
    assert 0 == worker.restarts


async def test_a_restart_that_times_out_is_worker_unavailable(monkeypatch):
    """The worker dies and its replacement does not say ready in time: the caller gets
    WorkerUnavailable (its NN fallback), not a TimeoutError from inside the restart."""
    from pathguard.planning import worker as planner_worker

    async with PlannerWorker(margin_s=2.0) as worker:
        worker.kill()
        monkeypatch.setattr(planner_worker, "STARTUP_TIMEOUT_S", 0.0)
        with pytest.raises(WorkerUnavailable):
            await worker.plan(job(1))
        monkeypatch.setattr(planner_worker, "STARTUP_TIMEOUT_S", 30.0)
        assert (await worker.plan(job(2))).ok  # the next job starts a worker that answers


async def test_a_half_written_answer_never_holds_the_event_loop():
    """An answer whose bytes are still arriving is read off the loop: timers keep firing while the
    pipe holds a partial message, and the whole message arrives once the rest is written."""
    import multiprocessing as mp
    import os
    import pickle
    import struct

    worker = PlannerWorker(margin_s=1.0)
    ours, theirs = mp.Pipe(duplex=True)
    worker._start_reader(ours)
    payload = pickle.dumps(("answer", "x" * 200_000))
    header = struct.pack("!i", len(payload))
    ticks = 0

    async def ticker() -> None:
        nonlocal ticks
        while True:
            await asyncio.sleep(0.01)
            ticks += 1

    async def write_later() -> None:
        await asyncio.to_thread(os.write, theirs.fileno(), header + payload[:1000])
        await asyncio.sleep(0.5)
        await asyncio.to_thread(os.write, theirs.fileno(), payload[1000:])

    counting = asyncio.create_task(ticker())
    writing = asyncio.create_task(write_later())
    got = await worker._recv(5.0)
    counting.cancel()
    await writing
    assert ("answer", "x" * 200_000) == got
    assert ticks >= 25  # ~50 in the half second the message was incomplete
    theirs.close()
    await worker.stop()
    ours.close()


async def test_a_job_with_a_flown_search_is_given_its_budget_and_its_tour_flies_no_longer():
    """Before takeoff the SGA's tour is improved for the aircraft's flight in the worker: the worker is not
    taken for hung while that search runs past the SGA's deadline, and what it answers flies no longer."""
    from pathguard.planning import FlownSearch, plan_route
    from pathguard.planning.flown import FlyingModel, predict_flown

    rng = np.random.default_rng(2)
    pts = [(0.0, 0.0), *map(tuple, (rng.uniform(-250.0, 250.0, (24, 2)) + np.array([0.0, 300.0])).tolist())]
    plane = FlyingModel(22.0, 65.0, 15.0, 0.75)
    flown = FlownSearch(plane, 15.0, budget_s=3.0)
    async with PlannerWorker(margin_s=0.3) as worker:  # 3 s of search, far past deadline + margin
        result = await worker.plan(PlanJob(epoch=1, points=pts, start=0, end=None, closed=True, deadline_s=0.2,
                                           seed=2, flown=flown))
    assert result.ok and result.flown_moves > 0 and sorted(result.order) == list(range(len(pts)))
    xy = np.array(pts)
    polyline = plan_route(xy, algorithm="sga", seed=2)
    assert predict_flown(np.array(result.waypoints_xy), 15.0, plane).length_m < \
        predict_flown(polyline.waypoints_xy, 15.0, plane).length_m


async def test_a_job_with_a_flight_check_answers_the_route_with_guide_points_that_fly_it_clear():
    """In-flight replans are flown through the aircraft's guidance in the worker: a hairpin beside a mast
    (``tests/planning/test_flyable.py``) comes back with guide points, and its flight clears the mast."""
    import math

    from pathguard.planning.flown import FlyingModel, predict_flown
    from pathguard.planning.flyable import RouteCheck

    mast, a, b, start = (0.0, 0.0, 12.0), (19.2, -24.3), (-620.0, 678.0), (-40.0, -80.0)
    heading = math.atan2(a[1] - start[1], a[0] - start[0])
    plane = FlyingModel(10.0, 45.0, 15.0, 0.75)
    check = RouteCheck(plane, 15.0, 15.0, start_xy=start, start_heading_rad=heading, budget_s=2.0)
    keep_out = [(0.0, 0.0, math.hypot(*a) - 1.0)]
    async with PlannerWorker(margin_s=0.3) as worker:
        plain = await worker.plan(PlanJob(epoch=1, points=[a, b], start=0, end=1, obstacles=keep_out, algorithm="nn"))
        checked = await worker.plan(PlanJob(epoch=2, points=[a, b], start=0, end=1, obstacles=keep_out,
                                            algorithm="nn", check=check, bodies=[mast]))
    assert plain.ok and plain.guides == 0 and plain.flown_clearance_m is None
    assert checked.ok and checked.guides >= 1 and not checked.conflict and checked.order == plain.order

    def clearance(waypoints) -> float:
        pred = predict_flown(np.vstack([start, waypoints]), 15.0, plane, start_heading_rad=heading, dt_s=0.05,
                             track_every_s=0.05)
        return float(np.hypot(*pred.track_xy.T).min() - mast[2])

    assert clearance(plain.waypoints_xy) < 0.0 < 12.0 < clearance(checked.waypoints_xy)


async def test_a_given_route_with_a_flight_check_keeps_its_order():
    """A resume route (``algorithm="given"``) is checked as it is: the hairpin beside the mast gets its
    guide points, and the points after it stay in the order given, where nearest neighbour reorders them."""
    import math

    from pathguard.planning.flown import FlyingModel, predict_flown
    from pathguard.planning.flyable import RouteCheck

    mast, start = (0.0, 0.0, 12.0), (-40.0, -80.0)
    points = [(19.2, -24.3), (-320.0, 350.0), (-300.0, 330.0), (-620.0, 678.0)]  # the far point first
    heading = math.atan2(points[0][1] - start[1], points[0][0] - start[0])
    plane = FlyingModel(10.0, 45.0, 15.0, 0.75)
    check = RouteCheck(plane, 15.0, 15.0, start_xy=start, start_heading_rad=heading, budget_s=2.0)
    keep_out = [(0.0, 0.0, math.hypot(*points[0]) - 1.0)]
    job = {"points": points, "start": 0, "end": 3, "obstacles": keep_out, "check": check, "bodies": [mast]}
    async with PlannerWorker(margin_s=0.3) as worker:
        nn = await worker.plan(PlanJob(epoch=1, algorithm="nn", **job))
        given = await worker.plan(PlanJob(epoch=2, algorithm="given", **job))
    assert nn.ok and nn.order == [0, 2, 1, 3]
    assert given.ok and given.order == [0, 1, 2, 3] and given.guides >= 1 and not given.conflict
    assert [i for i in given.point_index if i >= 0] == [0, 1, 2, 3]
    pred = predict_flown(np.vstack([start, given.waypoints_xy]), 15.0, plane, start_heading_rad=heading, dt_s=0.05,
                         track_every_s=0.05)
    assert float(np.hypot(*pred.track_xy.T).min() - mast[2]) > 12.0
