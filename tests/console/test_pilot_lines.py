"""The pilot's lines: what the default level shows on a terminal, and what it leaves to the record."""

from __future__ import annotations

import io

from pathguard.console.live_view import LiveView, status_line
from pathguard.logs import configure_logging, flush_logs, get_logger


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def logged(level: str, emit) -> str:
    stream = Tty()
    view = LiveView(stream, lambda: "t 1.0 s | status")
    configure_logging(level, stream=view.log_sink, queued=True)
    emit(get_logger("test"))
    flush_logs()
    return stream.getvalue()


def test_info_events_a_pilot_reads_become_short_lines_and_the_rest_is_dropped() -> None:
    def emit(log) -> None:
        log.info("decision", case=3, bits="00011", decision="left", head_range_m=19.7)
        log.info("mission_item_reached", seq=4)
        log.info("mode", mode="GUIDED", by="pathguard")
        log.info("mode", mode="FBWA", by="other")
        log.info("autopilot_statustext", severity=6, text="Reached waypoint #3")
        log.info("autopilot_statustext", severity=2, text="PreArm: Throttle below failsafe")
        log.warning("upload_not_verified", items=5)

    text = logged("info", emit)
    assert "decision: Table 1 case 3 (00011) -> left, head 19.7 m" in text
    assert "mode FBWA (not set by pathguard)" in text and "GUIDED" not in text
    assert "autopilot: PreArm: Throttle below failsafe" in text and "Reached waypoint" not in text
    assert "mission_item_reached" not in text
    assert "upload_not_verified" in text and "items=5" in text  # warnings in full


def test_debug_shows_everything_in_full() -> None:
    text = logged("debug", lambda log: log.info("mission_item_reached", seq=4))
    assert "mission_item_reached" in text and "seq=4" in text


def test_the_status_line_before_the_flight_says_what_it_waits_for() -> None:
    assert "t     2.5 s | waiting for position and home..." == status_line(None, 2.5, "waiting for position and home")


def test_a_log_line_clears_the_status_row_and_the_status_is_drawn_again_below_it() -> None:
    stream = Tty()
    view = LiveView(stream, lambda: "t 1.0 s | AUTO | " + "x" * 500)
    view.redraw()
    view.log_sink.write("first line\nsecond ")
    view.log_sink.write("line\n")
    out = stream.getvalue()
    status = out[out.index("t 1.0 s"):].split("\r")[0]
    assert len(status) < 500  # cut to the terminal's width: a wrapped line could not be redrawn in place
    assert out.endswith("\r\x1b[2Kfirst line\n" + status + "\r\x1b[2Ksecond line\n" + status)
