"""`pathguard run` started by hand on a terminal: the same live view as `pathguard sim`."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pathguard.testing.terminal import STATUS, run_on_pty

from .run_kit import PATHGUARD, link_url, new_port, sim_autopilot, write_config

pytestmark = pytest.mark.slow


@pytest.mark.timeout(90)
def test_run_on_a_terminal_keeps_its_status_line_below_the_pilot_lines(tmp_path: Path) -> None:
    config = write_config(tmp_path, ready_when="link", service="start_mission = true")
    port = new_port()
    with sim_autopilot(port):
        run = run_on_pty([str(PATHGUARD), "run", "--config", str(config), "--connect", link_url(port)],
                         cwd=str(tmp_path), timeout_s=60,
                         stop_when=lambda out: "mission started" in out and re.search(r"\| AUTO \| TPs", out))
    assert 0 == run.exit_code, run.output[-3000:]
    terminal = run.terminal
    assert any(re.search(r"\| AUTO \| TPs 0/11 \| alt", s) for s in terminal.status_drawn), terminal.status_drawn[-3:]
    assert STATUS.match(terminal.rows[-1]), terminal.rows[-3:]  # the last status stays, on its own row
    assert any("waiting for autopilot" in s for s in terminal.status_drawn)
    rows = [r for r in terminal.rows if r.strip()]
    assert any("mission started" in r for r in rows), rows
    assert not any(STATUS.search(r) and re.search(r"\d\d:\d\d:\d\d  ", r) for r in rows), rows
    assert not any("mission_item_reached" in r or "link_up" in r for r in rows), rows
    assert not terminal.unknown_escapes
