"""The SGA worker: a separate process that replans, and its asyncio client.

The event loop never runs planner code, nor waits on the pipe: the client sends one job at a time,
and a reader thread hands each answer to the loop whole. Every job carries an epoch; a shared
counter holds the newest epoch so the worker abandons a superseded job at its next cancel
check (at least once per generation). A worker that dies, or stays silent past its deadline
plus a margin, is killed and restarted; the caller keeps flying its NN route meanwhile.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from pathguard.logs import configure_logging, get_logger

log = get_logger("planner_worker")

STARTUP_TIMEOUT_S = 30.0  # spawn + numpy import on a slow board
READER_POLL_S = 0.02  # how soon the pipe's reader thread notices stop()
WORKER_NICE = 10  # niceness added to the worker: on a busy board the planner waits, the loop does not


@dataclass(frozen=True)
class PlanJob:
    """Plan an open path from ``points[start]`` over every point, ending at ``points[end]``."""

    epoch: int
    points: list[tuple[float, float]]
    start: int
    end: int | None
    closed: bool = False
    obstacles: list[tuple[float, float, float]] = field(default_factory=list)
    deadline_s: float = 0.5
    algorithm: str = "sga"
    seed: int | None = None
    params: Any = None  # an SgaParams or a preset name; None: the default preset
    flown: Any = None  # a FlownSearch: the tour improved for its flight, that much longer (before takeoff)
    # a RouteCheck: the route flown from the aircraft's pose past ``bodies`` (mapped x, y, radius), guide
    # points added where the flight enters a keep-out (``planning.flyable``), that much longer
    check: Any = None
    bodies: list[tuple[float, float, float]] = field(default_factory=list)
    hang_s: float = 0.0  # fault injection: the worker sleeps this long before planning
    slow_s: float = 0.0  # fault injection: the answer comes no sooner than this after the job began, unless superseded


@dataclass(frozen=True)
class PlanResult:
    epoch: int
    ok: bool
    order: list[int] = field(default_factory=list)
    waypoints_xy: list[tuple[float, float]] = field(default_factory=list)
    point_index: list[int] = field(default_factory=list)  # per waypoint: the point, -1 for a detour
    length_m: float = 0.0
    ms: float = 0.0
    error: str = ""
    flown_moves: int = 0  # moves the flown search kept (``PlanJob.flown``)
    accept_m: float | None = None  # the acceptance radius the flown search flies the TP waypoints with
    guides: int = 0  # guide points the flight check added (``PlanJob.check``)
    flown_clearance_m: float | None = None  # the checked flight's least margin outside every keep-out
    conflict: bool = False  # the checked flight still enters a keep-out
    check_cut_short: bool = False  # the flight check's wall-time cap stopped its search with a conflict left


def lower_priority(steps: int) -> str | None:
    """Add ``steps`` to this process's niceness (setpriority(2): the call systemd's
    SystemCallFilter must allow); the error, if the kernel or a seccomp filter refused."""
    try:
        now = os.getpriority(os.PRIO_PROCESS, 0)
        os.setpriority(os.PRIO_PROCESS, 0, min(19, now + steps))
    except OSError as exc:
        return f"setpriority: {exc.strerror or exc}"
    return None


def _worker_main(conn, newest_epoch) -> None:
    """Process entry point: answer jobs until the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the daemon owns Ctrl-C and stops us itself
    nice_error = lower_priority(WORKER_NICE)  # background work: the event loop wins every contended core
    # A spawned process starts with structlog's defaults (stdout): keep stdout for the parent.
    configure_logging("warning")
    import numpy as np

    from pathguard.planning import plan_route  # imported here: the parent never pays for it
    from pathguard.planning.flyable import make_flyable

    conn.send(("ready", os.getpid(), nice_error))
    while True:
        try:
            job: PlanJob = conn.recv()
        except (EOFError, OSError):
            return
        t0 = time.perf_counter()
        if job.hang_s:
            time.sleep(job.hang_s)
        try:
            route = plan_route(
                job.points, start=job.start, end=job.end, closed=job.closed, algorithm=job.algorithm,
                deadline_s=job.deadline_s, seed=job.seed, obstacles=job.obstacles,
                cancel=lambda epoch=job.epoch: newest_epoch.value != epoch, params=job.params, flown=job.flown)
            xy, index, checked = route.waypoints_xy, route.point_index, None
            if job.check is not None:
                with contextlib.suppress(BrokenPipeError, OSError):
                    conn.send(("checking", job.epoch))  # alive: the check's own time cap starts now
                try:
                    checked = make_flyable(xy, index, job.bodies, job.check,
                                           cancel=lambda epoch=job.epoch: newest_epoch.value != epoch)
                    xy, index = checked.waypoints_xy, checked.point_index
                except Exception as exc:  # the route planned still stands: better unchecked than none
                    log.error("flight_check_failed", epoch=job.epoch, error=f"{type(exc).__name__}: {exc}")
            result = PlanResult(job.epoch, True, list(map(int, route.order)),
                                [tuple(map(float, p)) for p in xy], list(map(int, index)),
                                float(np.hypot(*np.diff(xy, axis=0).T).sum()) if checked else float(route.length_m),
                                (time.perf_counter() - t0) * 1000.0, flown_moves=route.flown_moves,
                                accept_m=route.accept_m,
                                guides=checked.guides if checked else 0,
                                flown_clearance_m=round(float(checked.clearance_m), 2) if checked else None,
                                conflict=bool(checked.conflict) if checked else False,
                                check_cut_short=bool(checked.cut_short) if checked else False)
        except Exception as exc:  # the worker reports, the daemon decides
            result = PlanResult(job.epoch, False, error=f"{type(exc).__name__}: {exc}",
                                ms=(time.perf_counter() - t0) * 1000.0)
        while time.perf_counter() - t0 < job.slow_s and newest_epoch.value == job.epoch:
            time.sleep(0.005)  # a slow board: still answering, and still stopping when superseded
        try:
            conn.send(result)
        except (BrokenPipeError, OSError):
            return


@dataclass(frozen=True)
class _Closed:
    error: BaseException


class WorkerUnavailable(RuntimeError):
    """The worker died or hung; the job was abandoned and the worker restarted."""


class PlannerWorker:
    """Owns the worker process. ``await plan(job)`` returns its result or raises."""

    def __init__(self, *, margin_s: float = 0.5) -> None:
        self.margin_s = margin_s
        self._ctx = mp.get_context("spawn")
        self._newest = self._ctx.Value("q", 0, lock=False)
        self._proc: mp.process.BaseProcess | None = None
        self._conn = None
        self._lock = asyncio.Lock()
        self.restarts = 0
        self.jobs = 0
        self.kill_next_job = False  # fault injection: SIGKILL the process right after it takes the next job
        self.nice_error: str | None = None  # why the worker could not lower its priority, if it could not
        self.last_failure: str | None = None  # why the last restart was needed
        self._reader: threading.Thread | None = None
        self._inbox: asyncio.Queue | None = None
        self._reader_stop: threading.Event | None = None

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    async def start(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_worker_main, args=(child, self._newest), name="pathguard-planner",
                                 daemon=True)
        # Spawning forks and execs a fresh interpreter: a thread keeps the loop free meanwhile.
        await asyncio.to_thread(proc.start)
        child.close()
        self._proc, self._conn = proc, parent
        self._start_reader(parent)
        try:
            hello = await self._recv(STARTUP_TIMEOUT_S)
        except (TimeoutError, EOFError, OSError) as exc:
            await self.stop()
            raise WorkerUnavailable(f"planner worker did not start within {STARTUP_TIMEOUT_S:g} s: "
                                    f"{type(exc).__name__}") from None
        if not (isinstance(hello, tuple) and hello[0] == "ready"):
            await self.stop()
            raise WorkerUnavailable(f"planner worker did not start: {hello!r}")
        self.nice_error = hello[2] if len(hello) > 2 else None
        if self.nice_error is not None:
            log.warning("worker_not_niced", pid=proc.pid, error=self.nice_error,
                        hint="allow setpriority in the unit's SystemCallFilter")
        log.info("worker_started", pid=proc.pid, niced=self.nice_error is None)

    def supersede(self, epoch: int) -> None:
        """Tell a running job that the situation changed: it stops at its next cancel check."""
        self._newest.value = epoch

    async def plan(self, job: PlanJob) -> PlanResult:
        async with self._lock:
            if self._proc is None or not self._proc.is_alive():
                self.last_failure = f"planner worker found dead before epoch {job.epoch}"
                await self._restart_whole("dead")
            self._newest.value = job.epoch
            self.jobs += 1
            try:
                self._conn.send(job)
                if self.kill_next_job:  # fault injection: killed with the job in hand
                    self.kill_next_job = False
                    self.kill()
                # Silent past the planner's time (a hang) is a failure; the flight check, told as it starts,
                # has its own cap: a long check is not taken for a hung planner, nor a hang for a long check.
                flown_s = job.flown.budget_s if job.flown is not None else 0.0
                timeout_s = job.deadline_s + flown_s + job.slow_s + self.margin_s
                while True:
                    result = await self._recv(timeout_s)
                    if result == ("checking", job.epoch) and job.check is not None:
                        timeout_s = job.check.budget_s + job.slow_s + self.margin_s
                    elif isinstance(result, PlanResult) and result.epoch == job.epoch:
                        return result
            except (TimeoutError, EOFError, OSError, BrokenPipeError) as exc:
                reason = "hung" if isinstance(exc, TimeoutError) else "died"
                self.last_failure = f"planner worker {reason} on epoch {job.epoch}"
                await self._restart_whole(reason)
                raise WorkerUnavailable(self.last_failure) from None
            except asyncio.CancelledError:
                # Our caller moved on: the job must not linger in the worker.
                self._newest.value = -1
                raise

    def _start_reader(self, conn: Any) -> None:
        """A thread reads the pipe: a large result (or one the worker is still writing) never holds
        the loop; each message reaches the loop whole, through a queue."""
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue = asyncio.Queue()
        stop = threading.Event()
        self._inbox, self._reader_stop = queue, stop

        def put(item: Any) -> None:
            with contextlib.suppress(RuntimeError):  # the loop has closed: nobody waits any more
                loop.call_soon_threadsafe(queue.put_nowait, item)

        def read() -> None:
            # poll() with a timeout, not a bare recv(): stop() ends this thread promptly even while the
            # pipe stays open (a killed worker's end may be held a while by multiprocessing's spawn).
            while not stop.is_set():
                try:
                    if conn.poll(READER_POLL_S):
                        put(conn.recv())
                except (EOFError, OSError) as exc:
                    put(_Closed(exc))
                    return

        self._reader = threading.Thread(target=read, name="pathguard-planner-pipe", daemon=True)
        self._reader.start()

    async def _recv(self, timeout_s: float) -> Any:
        item = await asyncio.wait_for(self._inbox.get(), timeout_s)
        if isinstance(item, _Closed):
            self._inbox.put_nowait(item)  # every later read sees it too
            raise EOFError(f"planner worker pipe closed: {item.error!r}")
        return item

    async def _restart_whole(self, reason: str) -> None:
        """``_restart``, finished even when the caller is cancelled meanwhile (its job superseded by a newer
        situation, whose replan needs this worker anyway): a restart cut short leaves a process whose hello
        answers the next job, or one nobody owns. A second cancellation (a shutdown) cuts it short."""
        task = asyncio.ensure_future(self._restart(reason))
        try:
            await asyncio.shield(task)
        except asyncio.CancelledError:
            if task.done():
                raise
            with contextlib.suppress(WorkerUnavailable):  # the next job starts it again; this caller moved on
                await task  # a second cancellation reaches the restart through this await
            raise

    async def _restart(self, reason: str) -> None:
        """Stop and start again; a start that fails or times out is ``WorkerUnavailable`` (the caller's
        NN fallback), never a stray TimeoutError."""
        log.warning("worker_restart", reason=reason, pid=self.pid)
        await self.stop()
        self.restarts += 1
        await self.start()

    def kill(self) -> None:
        """Fault injection and tests: kill the process as the OOM killer would."""
        if self._proc is not None and self._proc.pid:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self._proc.pid, signal.SIGKILL)

    async def stop(self) -> None:
        proc, conn, reader = self._proc, self._conn, self._reader
        self._proc = self._conn = self._reader = None
        if self._reader_stop is not None:
            self._reader_stop.set()
        if proc is not None:
            if proc.is_alive():
                proc.kill()
            await asyncio.to_thread(proc.join, 2.0)
        if reader is not None:
            await asyncio.to_thread(reader.join, 2.0)
        if conn is not None and (reader is None or not reader.is_alive()):
            conn.close()  # not under a thread still reading it (its fd number could be reused)

    async def __aenter__(self) -> PlannerWorker:
        await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.stop()
