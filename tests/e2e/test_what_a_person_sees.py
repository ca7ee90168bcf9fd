"""What a person sees: `pathguard sim` on a real pseudo-terminal, and the record it leaves.

One figure6 flight (speedup 25) runs once with stdin, stdout and stderr on a pty 160 columns wide;
the tests read the terminal's rows back (carriage return, erase-row and newline applied as a
terminal applies them) and the record folder: pictures, tlog, and `pathguard review`.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from pathguard.testing.terminal import STATUS, Terminal, run_on_pty

pytestmark = pytest.mark.slow

COLUMNS = 160
LOG = re.compile(r"^\d\d:\d\d:\d\d  |^\d{4}-\d\d-\d\dT")  # a pilot line or a full log line


@dataclass
class Flight:
    out: Path
    terminal: Terminal
    exit_code: int
    raw: str


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Flight:
    out = tmp_path_factory.mktemp("figure6-pty") / "record"
    run = run_on_pty([sys.executable, "-m", "pathguard", "sim", "--scenario", "figure6", "--speedup", "25",
                      "--out", str(out)], columns=COLUMNS)
    return Flight(out=out, terminal=run.terminal, exit_code=run.exit_code, raw=run.output)


def test_the_flight_completes_on_a_terminal(flight: Flight) -> None:
    assert 0 == flight.exit_code, flight.raw[-3000:]


def test_log_lines_never_share_a_row_with_the_status_line(flight: Flight) -> None:
    rows = flight.terminal.rows
    status_rows = [r for r in rows if STATUS.match(r)]
    log_rows = [r for r in rows if LOG.match(r)]
    assert log_rows and flight.terminal.status_drawn
    for row in rows:
        # A status line and a log line in one row would show as one inside the other.
        assert not (STATUS.search(row) and LOG.search(row[1:])), row
        assert not (LOG.match(row) and "| TPs " in row), row
    # The status line stays on its own row until the end: at most one is left in the scrollback (the last).
    assert len(status_rows) <= 1, status_rows
    assert not flight.terminal.unknown_escapes


def test_the_status_line_names_the_mode_and_fits_the_terminal(flight: Flight) -> None:
    drawn = flight.terminal.status_drawn
    assert any("| AUTO |" in s for s in drawn) and any("| GUIDED |" in s for s in drawn), drawn[-5:]
    assert not any(re.search(r"\| MODE_\d+ \||\| \d+ \|", s) for s in drawn)
    assert all(len(s) < COLUMNS for s in drawn)
    flying = [s for s in drawn if "| TPs " in s]
    assert flying and all(k in flying[-1] for k in ("alt ", "as ", "head", "left", "lidar", "link up"))
    assert any(re.search(r"HEAD\[\d+\.\d\]", s) for s in drawn), "a blocked head sector is shown as blocked"


def test_at_the_default_level_only_what_a_pilot_reads(flight: Flight) -> None:
    text = "\n".join(flight.terminal.rows)
    for wanted in ("obstacle head", "decision: Table 1 case", "reroute", "replanned route active",
                   "TP TP11 reached", "home: 11 TPs visited"):
        assert wanted in text, wanted
    for noise in ("mission_item_reached", "Reached waypoint", "sim_autopilot", "upload_verified", "link_up"):
        assert noise not in text, noise


def test_the_record_holds_both_pictures_with_their_panels(flight: Flight) -> None:
    from matplotlib.image import imread

    from pathguard.report.record import load_record
    from pathguard.report.timeline_png import timeline_figure

    for name in ("route.png", "timeline.png"):
        image = imread(flight.out / name)
        assert image.shape[0] > 500 and image.shape[1] > 500 and image.std() > 0.05, name
    review = load_record(flight.out)
    assert not review.problems
    # Every verified upload is in the record, figure6's story in its order (the tour, the NN reroute, the SGA
    # replan). A loaded machine's flight may add routes of its own between or after: a resume (the map grew onto
    # the route in force), a LIDAR failsafe's raised route and its clearing (readings late on a starved loop).
    events = [json.loads(line) for line in (flight.out / "events.jsonl").read_text().splitlines()]
    routes = [r["source"] for r in review.routes]
    assert routes == [e["source"] for e in events if e["kind"] == "upload" and e.get("verified")]
    story = iter(routes)
    assert "initial" == routes[0] and all(step in story for step in ("nn", "sga")), routes
    assert len(review.samples) > 500
    figure = timeline_figure(review)
    labels = " ".join(f"{ax.get_title()} {ax.get_ylabel()}".lower() for ax in figure.axes)
    for panel in ("range", "blocked", "mode", "altitude", "clearance"):
        assert panel in labels, labels


def test_the_sim_tlog_opens_with_pymavlink_and_holds_the_mission_upload(flight: Flight) -> None:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(flight.out / "flight.tlog"))
    kinds: dict[str, int] = {}
    counts: list[int] = []
    while (msg := conn.recv_match()) is not None:
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        if msg.get_type() == "MISSION_COUNT":
            counts.append(msg.count)
    events = [json.loads(line) for line in (flight.out / "events.jsonl").read_text().splitlines()]
    started = next(e for e in events if e["kind"] == "mission_started")
    assert counts and counts[0] == started["items"], (counts, started)
    assert kinds.get("MISSION_ITEM_INT", 0) >= counts[0] - 1 and kinds.get("MISSION_ACK", 0) >= 1
    assert kinds.get("HEARTBEAT", 0) > 10 and kinds.get("GLOBAL_POSITION_INT", 0) > 100


def test_review_redraws_a_sim_record_and_tells_the_flight(flight: Flight, tmp_path: Path) -> None:
    out = tmp_path / "pictures"
    run = subprocess.run([sys.executable, "-m", "pathguard", "review", str(flight.out), "--out", str(out)],
                         capture_output=True, text=True, timeout=60)
    assert 0 == run.returncode, run.stderr
    assert (out / "route.png").stat().st_size > 10_000 and (out / "timeline.png").stat().st_size > 10_000
    assert "figure6" in run.stdout and "completed" in run.stdout and "TPs visited 11/11" in run.stdout
    assert "decision: Table 1 case" in run.stdout and "reroute" in run.stdout
