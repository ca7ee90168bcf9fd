"""Helpers for the `pathguard run` tests: a real notify socket, the daemon as a real process,
and the built-in simulated autopilot on loopback UDP."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from pathguard.service.sim_flight import free_udp_port, write_scenario_mission
from pathguard.sim.autopilot import SimAutopilot
from pathguard.sim.scenario import load_scenario
from pathguard.testing import NotifyListener

REPO = Path(__file__).resolve().parents[2]
PATHGUARD = Path(sys.executable).parent / "pathguard"
MISSION = REPO / "config" / "missions" / "figure6.plan"


def write_config(folder: Path, extra: str = "", *, mission: Path = MISSION, ready_when: str = "lidar",
                 service: str = "") -> Path:
    """A config for a test run: its own state dir, ``extra`` sections, ``service`` keys under [service]."""
    state = folder / "state"
    path = folder / "pathguard.toml"
    path.write_text(f'[service]\nready_when = "{ready_when}"\n{service}\n'
                    f'[mission]\nfile = "{mission}"\n[log]\nstate_dir = "{state}"\n{extra}')
    return path


@dataclass
class RunProcess:
    """``pathguard run`` as a child process, with the environment systemd would give it."""

    proc: subprocess.Popen
    log_path: Path

    @property
    def pid(self) -> int:
        return self.proc.pid

    def signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def wait(self, timeout_s: float) -> int:
        return self.proc.wait(timeout_s)

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

    def children(self) -> set[int]:
        """Process ids of its children (the planner worker and multiprocessing's helpers)."""
        pids: set[int] = set()
        for task in Path(f"/proc/{self.pid}/task").glob("*/children"):
            with contextlib.suppress(OSError):
                pids |= {int(p) for p in task.read_text().split()}
        return pids

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


def start_run(folder: Path, config: Path, url: str, notify: NotifyListener | None, *, watchdog_usec: int | None = None,
              stall_s: float | None = None, extra_args: tuple[str, ...] = (),
              state_directory: Path | None = None) -> RunProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID",
                                                               "STATE_DIRECTORY")}
    if notify is not None:
        env["NOTIFY_SOCKET"] = notify.env_value
    if watchdog_usec is not None:
        env["WATCHDOG_USEC"] = str(watchdog_usec)
    if stall_s is not None:
        env["PATHGUARD_TEST_STALL_S"] = str(stall_s)
    if state_directory is not None:
        env["STATE_DIRECTORY"] = str(state_directory)  # what systemd's StateDirectory= sets
    log_path = folder / "run.log"
    out = log_path.open("w")
    proc = subprocess.Popen([str(PATHGUARD), "run", "--config", str(config), "--connect", url, *extra_args],
                            env=env, stdout=out, stderr=subprocess.STDOUT, cwd=folder)
    out.close()
    return RunProcess(proc, log_path)


@contextlib.contextmanager
def sim_autopilot(port: int, **kw) -> Iterator[SimAutopilot]:
    """The simulated ArduPlane sending to ``udpin://127.0.0.1:port`` (where pathguard listens)."""
    kw.setdefault("warmup_s", 0.5)
    sim = SimAutopilot(f"udpout:127.0.0.1:{port}", **kw).start()
    try:
        yield sim
    finally:
        sim.stop()


def link_url(port: int) -> str:
    return f"udpin://127.0.0.1:{port}"


def new_port() -> int:
    return free_udp_port()


def record_folders(config_folder: Path) -> list[Path]:
    records = config_folder / "state" / "records"
    return sorted(records.iterdir()) if records.is_dir() else []


def read_events(folder: Path) -> list[dict]:
    path = folder / "events.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with contextlib.suppress(OSError):
        if Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1].startswith("Z"):
            return False  # a zombie has exited; only its parent has not reaped it yet
    return True


def stop_gracefully(run: RunProcess, sig: int = signal.SIGTERM, timeout_s: float = 5.0) -> tuple[int, float]:
    """Send ``sig``; the exit code and the seconds until the process exited."""
    t0 = time.monotonic()
    run.signal(sig)
    code = run.wait(timeout_s + 5.0)
    return code, time.monotonic() - t0


def scenario_mission_file(folder: Path, scenario_path: Path) -> Path:
    """The scenario's TPs as a .waypoints mission file (what `pathguard run` flies)."""
    return write_scenario_mission(load_scenario(scenario_path), folder / f"{scenario_path.stem}.waypoints")
