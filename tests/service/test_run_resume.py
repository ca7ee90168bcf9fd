"""Crash-only service: `pathguard run` SIGKILLed in flight and started again, as systemd would, carries
the flight on. right_turn (a tower on the first leg, turned round to the right) against the built-in
autopilot and ArduPlane SITL, killed in cruise, right after the reflex of a reroute, and in the middle
of an upload: the flight ends at Home with every TP passed exactly
once, no new takeoff, and every restart adopting the flight instead of starting it."""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from pathguard.sim.scenario import load_scenario

from .run_kit import (
    REPO,
    link_url,
    new_port,
    read_events,
    record_folders,
    scenario_mission_file,
    sim_autopilot,
    start_run,
    write_config,
)

SCENARIO = REPO / "config" / "scenarios" / "right_turn.toml"
SPEEDUP = 5.0
SITL_SPEEDUP = 5.0  # SITL keeps 5x beside three daemon processes' start-ups on 2 cores
HOME_PASS = 3  # the mission item flying back over Home after the takeoff (1 NAV_TAKEOFF, 2 the turn point)
FAILSAFE_SPEEDUP = 15.0  # no obstacle on that flight: nothing to react to in time
HONEST_FRACTION = 0.8  # the failsafe flight's autopilot clock must run at least this fraction of its speedup
PASS_M = 20.0  # within this of a TP counts as passing it (acceptance radius 15 m)
LEAVE_M = 60.0  # ... and a second pass needs the aircraft to have gone this far away first


@dataclass
class Track:
    """The aircraft's true (east, north, altitude, armed), sampled from its own thread."""

    sample: Callable[[], tuple[float, float, float, bool] | None]
    points: list[tuple[float, float, float, bool]] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self) -> None:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            point = self.sample()
            if point is not None:
                self.points.append(point)
            time.sleep(0.02)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


def passes(track: list[tuple[float, float, float, bool]], xy: tuple[float, float]) -> int:
    """How many times the track came within PASS_M of ``xy`` (leaving LEAVE_M between two passes)."""
    count, near = 0, False
    for e, n, _, _ in track:
        d = math.hypot(e - xy[0], n - xy[1])
        if not near and d < PASS_M:
            count, near = count + 1, True
        elif near and d > LEAVE_M:
            near = False
    return count


def _wait(predicate, timeout_s: float, what: str, run) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert run.proc.poll() is None, f"pathguard run exited while waiting for {what}:\n{run.output()[-3000:]}"
        assert time.monotonic() < deadline, f"no {what} within {timeout_s} s:\n{run.output()[-3000:]}"
        time.sleep(0.005)


def fly_with_kills(tmp_path: Path, url: str, track: Track, kill_points: list) -> list[list[dict]]:
    """`pathguard run` on the scenario, SIGKILLed at each kill point in turn and started again (as
    systemd's Restart= would); the last run flies to the end. The events of every run."""
    config = write_config(tmp_path, f'[lidar]\nworld = "{SCENARIO}"\n',
                          mission=scenario_mission_file(tmp_path, SCENARIO), service="start_mission = true")
    runs, kills, code = [], [], None
    try:
        for kill_point in (*kill_points, None):
            run = start_run(tmp_path, config, url, None)
            runs.append(run)
            if kill_point is None:
                code = run.wait(240)
                break
            _wait(kill_point(), 120.0, kill_point.__name__, run)
            run.proc.send_signal(signal.SIGKILL)
            run.wait(10)
            kills.append(len(track.points))
            time.sleep(0.3)  # systemd's RestartSec, shortened
    finally:
        for run in runs:
            run.kill()
        track.stop()
    assert 0 == code, runs[-1].output()[-4000:]
    records = record_folders(tmp_path)
    assert len(kill_points) + 1 == len(records)
    runs_events = [read_events(r) for r in records]
    assert all("mission_started" not in [e["kind"] for e in ev] for ev in runs_events[1:])
    assert all(any(e["kind"] == "adopted" for e in ev) for ev in runs_events[1:])
    assert "home_reached" in [e["kind"] for e in runs_events[-1]]
    # The run that finished the flight drew its record's pictures itself; the killed ones could not.
    assert all((records[-1] / name).stat().st_size > 10_000 for name in ("route.png", "timeline.png"))
    # Not a new flight: never disarmed, never back on the ground, from the first kill on.
    after_kill = track.points[kills[0]:]
    assert all(armed for *_, armed in after_kill)
    assert min(alt for _, _, alt, _ in after_kill[: len(after_kill) * 9 // 10]) > 20.0
    scenario = load_scenario(SCENARIO)
    # Round the tower however often the daemon was killed near it.
    flown = np.array([(e, n, alt) for e, n, alt, _ in track.points], dtype=float)
    assert float(scenario.make_world().clearance_many(flown).min()) > 0.0
    # Every TP passed exactly once over all the runs.
    tps = [tuple(p[:2]) for p in scenario.tp_enu()]
    counts = {scenario.tp[i].name: passes(track.points, xy) for i, xy in enumerate(tps)}
    assert set(counts.values()) == {1}, counts
    return runs_events


def adoptions(runs_events: list[list[dict]]) -> list[dict]:
    return [next(e for e in ev if e["kind"] == "adopted") for ev in runs_events[1:]]


def upload_kill_flown_on(runs_events: list[list[dict]]) -> None:
    """The third kill landed before its upload verified (that run logged no upload), leaving a
    half-written mission on board: the last restart does not take it for its own plan and flies on."""
    assert not any(e["kind"] == "upload" for e in runs_events[2]), runs_events[2]
    adopted = adoptions(runs_events)
    assert adopted[2]["how"] in ("unknown_mission", "state_uploading"), adopted
    assert any(e["kind"] == "resume_route" for e in runs_events[3]), adopted


def mid_upload(received: Callable[[str], int]) -> Callable[[], Callable[[], bool]]:
    """A kill point: an upload has begun and two of its items have gone out (``received`` counts the
    message types the companion sent the autopilot)."""
    def kill_point() -> Callable[[], bool]:
        count0, state = received("MISSION_COUNT"), {}

        def check() -> bool:
            if received("MISSION_COUNT") > count0 and "items" not in state:
                state["items"] = received("MISSION_ITEM_INT")
            return "items" in state and received("MISSION_ITEM_INT") >= state["items"] + 2
        return check
    kill_point.__name__ = "mid_upload"
    return kill_point


@pytest.mark.timeout(420)
def test_sigkills_in_flight_and_restarts_finish_the_flight(tmp_path: Path) -> None:
    """The built-in autopilot, three SIGKILLs: in cruise, right after a reroute's reflex, and in the middle
    of the upload the restarted daemon makes; each restart adopts the flight and the last one finishes it."""
    port = new_port()
    # An upload long enough to land a kill in: ArduPlane's one item per loop, slowed to 50 ms wall an item.
    with sim_autopilot(port, scenario=SCENARIO, speedup=SPEEDUP, item_pacing_s=0.05 * SPEEDUP) as sim:
        def truth():
            t = sim.truth
            return t.e_m, t.n_m, t.alt_rel_m, t.armed

        def in_cruise():
            # In AUTO near cruise height, flying back over Home after the takeoff: a restart takes 1-2 s of wall
            # time, 50-100 m at this speedup, so the kill lands where that gap cannot carry the aircraft up to
            # the tower unwatched (on the leg to TP1 it is within that of it; at speedup 1 it would be 10-20 m).
            # Items: 1 the takeoff, 2 the point that decides the turn back, 3 the pass over Home.
            return lambda: (t := sim.truth).alt_rel_m > 20.0 and t.mode == 10 and t.mission_current == HOME_PASS

        def reflex_sent():  # the reroute's reposition is on the wire: a GUIDED detour, its upload next
            before = sim.received["COMMAND_INT"]
            return lambda: sim.received["COMMAND_INT"] > before

        runs_events = fly_with_kills(tmp_path, link_url(port), Track(truth),
                                     [in_cruise, reflex_sent, mid_upload(sim.received.__getitem__)])
    adopted = adoptions(runs_events)
    # The cruise kill: the persisted plan is the one on board. The reflex kill: a GUIDED detour, flown
    # on from where the aircraft is. The upload kill: the half-written mission is not ours.
    assert "state_plan" == adopted[0]["how"], adopted
    assert "GUIDED" == adopted[1]["mode"] and any(e["kind"] == "resume_route" for e in runs_events[2]), adopted
    # Killed the instant the reflex was on the wire: the obstacle it turned for, and the turn, were on disk
    # before it; the restart flies that turn on to the TP it committed to (TP 1), not back round the tower.
    assert adopted[1]["obstacles"] >= 1, adopted
    resumed = next(e for e in runs_events[2] if e["kind"] == "resume_route")
    assert ("adopted GUIDED turn", "TP 1") == (resumed["reason"], resumed["order"][0]), resumed
    upload_kill_flown_on(runs_events)


@pytest.mark.sitl
@pytest.mark.timeout(420)
def test_sigkills_in_flight_on_arduplane_sitl_finish_the_flight(tmp_path: Path, sitl_binary) -> None:
    """Real ArduPlane SITL (the scenario's Home, heading and aircraft), SIGKILLed in cruise, right after a
    reroute's reflex put it in GUIDED, and in the middle of the upload the restarted daemon makes (seen
    on the wire by a relay between the two): each restart adopts the flight and the last one finishes it."""
    from pathguard.geodesy import LocalFrame
    from pathguard.testing import ArduPlaneSitl, MavlinkTap

    scenario = load_scenario(SCENARIO)
    home = scenario.home
    frame = LocalFrame(home.lat_deg, home.lon_deg, home.alt_amsl_m)
    port = new_port()
    with MavlinkTap(port) as tap, ArduPlaneSitl.for_scenario(scenario, binary=sitl_binary, speedup=SITL_SPEEDUP,
                                                             port=tap.port) as sitl:
        def heartbeat():
            return sitl.latest("HEARTBEAT")

        def truth():
            t, hb = sitl.truth(), heartbeat()
            if t is None or hb is None:
                return None
            e, n = (float(v) for v in np.asarray(frame.en(t.lat_deg, t.lon_deg)).ravel()[:2])
            return e, n, t.alt_rel_m, bool(hb.base_mode & 128)

        def in_cruise():  # back over Home after the takeoff: the restart's gap cannot reach the tower (as above)
            def check() -> bool:
                t, hb, cur = sitl.truth(), heartbeat(), sitl.latest("MISSION_CURRENT")
                return (t is not None and hb is not None and cur is not None and hb.custom_mode == 10
                        and t.alt_rel_m > 20.0 and cur.seq == HOME_PASS)  # SITL's plane sinks to ~25 m in its turn back
            return check

        def in_guided():  # the reflex of a reroute: ArduPlane flies the GUIDED detour
            return lambda: heartbeat() is not None and heartbeat().custom_mode == 15

        runs_events = fly_with_kills(tmp_path, link_url(port), Track(truth),
                                     [in_cruise, in_guided, mid_upload(tap.count)])
    adopted = adoptions(runs_events)
    assert "state_plan" == adopted[0]["how"], adopted
    assert "GUIDED" == adopted[1]["mode"] and any(e["kind"] == "resume_route" for e in runs_events[2]), adopted
    upload_kill_flown_on(runs_events)


PLAIN = REPO / "config" / "scenarios" / "no_obstacle.toml"


@dataclass
class FailsafeAutopilot:
    """What the failsafe restart flight reads of its autopilot: where pathguard connects, the heights of
    the mission's waypoints on board, the autopilot's clock, and whether it cruises in AUTO past TP1."""

    url: str
    speedup: float
    waypoint_alts: Callable[[], list[float] | None]
    sim_time_s: Callable[[], float]
    alt_rel_m: Callable[[], float]
    cruising: Callable[[], bool]


def fly_failsafe_restart(tmp_path: Path, autopilot: FailsafeAutopilot) -> None:
    """A TFmini on a pseudo-terminal goes quiet in cruise: the failsafe raises the mission by
    failsafe_raise_m; SIGKILL, restart with the sensor still quiet: the restart adopts the raised
    mission and the failsafe with it (no upload, the altitude kept), and lowers it only once the
    sensor delivers again; the flight completes."""
    from pathguard.sim.emulators import Pty, TFminiEmulator

    scenario = load_scenario(PLAIN)
    cruise, raised = scenario.mission.cruise_alt_m, scenario.mission.cruise_alt_m + 30.0

    def all_at(height: float) -> bool:
        alts = autopilot.waypoint_alts()
        return bool(alts) and all(abs(z - height) < 0.1 for z in alts)

    pty = Pty.open()
    emulator = TFminiEmulator(pty.master, rate_hz=100.0, distance_cm=lambda k: 3900)
    emulator.start()
    config = write_config(tmp_path, f'[lidar]\ndriver = "tfmini"\nport = "{pty.path}"\nrate_hz = 100.0\n'
                          '[avoidance]\nlidar_failsafe = "continue_raised"\nfailsafe_raise_m = 30.0\n',
                          mission=scenario_mission_file(tmp_path, PLAIN), service="start_mission = true")
    runs = []
    try:
        first = start_run(tmp_path, config, autopilot.url, None)
        runs.append(first)
        clock0 = (time.monotonic(), autopilot.sim_time_s())
        _wait(autopilot.cruising, 120.0, "cruise", first)
        emulator.stop()
        _wait(lambda: all_at(raised), 30.0, "the raised mission on board", first)
        state_file = tmp_path / "state" / "flight_state.json"
        _wait(lambda: '"source":"failsafe"' in state_file.read_text() and '"failsafe":"continue_raised"'
              in state_file.read_text(), 5.0, "the failsafe in the persisted state", first)
        first.proc.send_signal(signal.SIGKILL)
        first.wait(10)
        killed_t, alt_killed = autopilot.sim_time_s(), autopilot.alt_rel_m()
        second = start_run(tmp_path, config, autopilot.url, None)
        runs.append(second)
        # 25 s simulated with the sensor still quiet (on the autopilot's clock: a loaded machine slows it).
        _wait(lambda: autopilot.sim_time_s() > killed_t + 25.0, 30.0, "25 simulated seconds", second)
        kept_raised, alt_quiet = all_at(raised), autopilot.alt_rel_m()
        emulator = TFminiEmulator(pty.master, rate_hz=100.0, distance_cm=lambda k: 3900)
        emulator.start()
        code = second.wait(200)
        rate = (autopilot.sim_time_s() - clock0[1]) / (time.monotonic() - clock0[0])
        lowered = all_at(cruise)
    finally:
        for run in runs:
            run.kill()
        emulator.stop()
        pty.close()
    assert 0 == code, runs[-1].output()[-3000:]
    # Honest at this speedup: the autopilot's clock kept up with it (measured: 15.0 built-in, 15.1 SITL).
    assert rate > HONEST_FRACTION * autopilot.speedup, f"the autopilot ran at {rate:.1f}x, not {autopilot.speedup:g}x"
    events = read_events(record_folders(tmp_path)[-1])
    kinds = [e["kind"] for e in events]
    adopted = next(e for e in events if e["kind"] == "adopted")
    # The raised plan on board, verified (state_plan) or killed while its read-back ran (state_uploading).
    assert adopted["how"] in ("state_plan", "state_uploading") and "continue_raised" == adopted["failsafe"], adopted
    # Kept raised: the mission on board still at the raised height, and the aircraft no lower than at the kill
    # (ArduPlane climbs to a raised waypoint along the leg, so how far it has got depends on the leg).
    assert kept_raised and alt_quiet > min(alt_killed, raised) - 2.0, (alt_quiet, alt_killed)
    assert "failsafe_cleared" in kinds and "home_reached" in kinds
    assert "upload" not in kinds[:kinds.index("failsafe_cleared")]  # nothing lowered it while the sensor was out
    assert lowered  # lowered once it delivered again


def _nav_alts(items) -> list[float] | None:
    """The heights of the mission's plain waypoints (MAV_CMD_NAV_WAYPOINT, relative frame), Home left out."""
    if items is None:
        return None
    return [float(it.z) for it in items[1:] if it.command == 16 and it.frame in (3, 6)]


@pytest.mark.timeout(300)
def test_a_restart_during_a_lidar_failsafe_keeps_the_raised_altitude(tmp_path: Path) -> None:
    """The failsafe restart flight against the built-in autopilot."""
    port = new_port()
    cruise = load_scenario(PLAIN).mission.cruise_alt_m
    with sim_autopilot(port, scenario=PLAIN, speedup=FAILSAFE_SPEEDUP) as sim:
        fly_failsafe_restart(tmp_path, FailsafeAutopilot(
            url=link_url(port), speedup=FAILSAFE_SPEEDUP, waypoint_alts=lambda: _nav_alts(sim.mission_items()),
            sim_time_s=lambda: sim.truth.sim_time_s, alt_rel_m=lambda: sim.truth.alt_rel_m,
            cruising=lambda: (sim.truth.mode == 10 and sim.truth.mission_current >= 3
                              and sim.truth.alt_rel_m > cruise - 5)))


@pytest.mark.sitl
@pytest.mark.timeout(300)
def test_a_restart_during_a_lidar_failsafe_on_arduplane_sitl_keeps_the_raised_altitude(
        tmp_path: Path, sitl_binary) -> None:
    """The failsafe restart flight on real ArduPlane SITL: its mission read back on a link of its own."""
    from pathguard.testing import ArduPlaneSitl

    scenario = load_scenario(PLAIN)
    cruise = scenario.mission.cruise_alt_m
    with ArduPlaneSitl.for_scenario(scenario, binary=sitl_binary, speedup=FAILSAFE_SPEEDUP) as sitl:
        def cruising() -> bool:
            t, hb, cur = sitl.truth(), sitl.latest("HEARTBEAT"), sitl.latest("MISSION_CURRENT")
            return (t is not None and hb is not None and cur is not None and hb.custom_mode == 10
                    and cur.seq >= 3 and t.alt_rel_m > cruise - 5)

        fly_failsafe_restart(tmp_path, FailsafeAutopilot(
            url=sitl.url, speedup=FAILSAFE_SPEEDUP, waypoint_alts=lambda: _nav_alts(sitl.mission_items(timeout_s=3.0)),
            sim_time_s=lambda: sitl.sim_time_s() or 0.0, alt_rel_m=lambda: sitl.truth().alt_rel_m,
            cruising=cruising))
