"""`pathguard run` flying a real mission against the simulator with RC-override actuation:
SIGTERM in the middle of a reflex override hands the surfaces back to the pilot before exit."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from pathguard.testing import NotifyListener

from .run_kit import (
    REPO,
    link_url,
    new_port,
    scenario_mission_file,
    sim_autopilot,
    start_run,
    stop_gracefully,
    write_config,
)

SCENARIO = REPO / "config" / "scenarios" / "left_turn.toml"
LEAVE, RELEASE = 65535, 0  # RC_CHANNELS_OVERRIDE channels 1-8: ignore / hand back to the radio


def _channels(msg) -> list[int]:
    return [getattr(msg, f"chan{i}_raw") for i in range(1, 9)]


def test_sigterm_during_a_reflex_override_releases_it_before_exit(tmp_path: Path) -> None:
    """The tower ahead triggers Table 1's left turn as RC override; SIGTERM then releases every
    overridden channel (value 0) and the daemon exits 0 within 5 s."""
    extra = (f'[autopilot]\nstream_rate_hz = 50.0\n[lidar]\nworld = "{SCENARIO}"\n'
             '[avoidance]\nactuation = "rc_override"\n')
    config = write_config(tmp_path, extra, mission=scenario_mission_file(tmp_path, SCENARIO),
                          service="start_mission = true")
    port = new_port()
    with NotifyListener() as notify, sim_autopilot(port, scenario=SCENARIO, speedup=8.0) as sim:
        run = start_run(tmp_path, config, link_url(port), notify)
        try:
            deadline = time.monotonic() + 60.0
            while sim.received["RC_CHANNELS_OVERRIDE"] == 0 and time.monotonic() < deadline and run.proc.poll() is None:
                time.sleep(0.005)
            assert sim.received["RC_CHANNELS_OVERRIDE"] > 0, run.output()[-3000:]
            holding = _channels(sim.received.last["RC_CHANNELS_OVERRIDE"])
            code, took = stop_gracefully(run, signal.SIGTERM)
            time.sleep(0.3)
            released = _channels(sim.received.last["RC_CHANNELS_OVERRIDE"])
            output = run.output()
            told = [t.text for t in sim.statustexts if t.compid == 195]
        finally:
            run.kill()
    # The ground station hears each line once (the event log calls its listeners once per event).
    assert 1 == told.count("pathguard: mission started"), told
    assert told and len(told) == len(set(told)), told
    overridden = [i for i, v in enumerate(holding) if v not in (LEAVE, RELEASE)]
    assert overridden, holding
    assert [RELEASE] * len(overridden) == [released[i] for i in overridden]
    assert (0, True) == (code, took < 5.0)
    # Released by the stop, not by the reflex running out: no release was logged before "stopping".
    first_release = output.index('"override_released"')
    assert output.index('"event": "stopping"') < first_release, output[first_release - 2000:first_release + 200]
