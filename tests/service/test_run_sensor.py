"""`pathguard run` with a hardware LIDAR driver on a real pseudo-terminal: READY waits for the sensor;
afterwards the watchdog follows the event loop only, so a sensor that goes quiet is the daemon's
failsafe to handle, not a restart that would leave the aircraft without avoidance."""

from __future__ import annotations

import time
from pathlib import Path

from pathguard.sim.emulators import Pty, TFminiEmulator
from pathguard.testing import NotifyListener

from .run_kit import link_url, new_port, sim_autopilot, start_run, stop_gracefully, write_config

RATE_HZ = 100.0


def test_watchdog_pings_go_on_when_the_sensor_goes_quiet(tmp_path: Path) -> None:
    """READY once the TFmini on the pty delivers; pings every 0.5 s while it streams and after it stops,
    while the status line says the LIDAR is unhealthy."""
    pty = Pty.open()
    emulator = TFminiEmulator(pty.master, rate_hz=RATE_HZ)
    emulator.start()
    config = write_config(tmp_path, f'[lidar]\ndriver = "tfmini"\nport = "{pty.path}"\nrate_hz = {RATE_HZ}\n')
    port = new_port()
    try:
        with NotifyListener() as notify, sim_autopilot(port):
            run = start_run(tmp_path, config, link_url(port), notify, watchdog_usec=1_000_000)
            try:
                t_ready, message = notify.wait_for("READY=1", 30.0)
                time.sleep(1.6)
                t_quiet = time.monotonic()
                emulator.stop()
                time.sleep(2.0)
                t_end = time.monotonic()
                pings = notify.times_of("WATCHDOG=1")
                statuses = [(t, m) for t, m in notify.stamped() if m.startswith("STATUS=")]
                code, _ = stop_gracefully(run)
            finally:
                run.kill()
    finally:
        emulator.stop()
        pty.close()
    assert message.endswith("lidar delivering")
    assert len([t for t in pings if t_ready < t <= t_quiet]) >= 2
    assert len([t for t in pings if t_quiet + 0.6 < t <= t_end]) >= 2
    assert any("lidar UNHEALTHY" in m for t, m in statuses if t > t_quiet), statuses
    assert 0 == code
