"""A tour planned for the flight a fast wing makes of it, flown on the built-in simulator."""

from __future__ import annotations

import pytest

from pathguard.testing import fly_honestly

pytestmark = [pytest.mark.slow, pytest.mark.timeout(400)]


async def test_a_survey_planned_for_a_fast_wing_is_flown_as_predicted_and_shorter(tmp_path,
                                                                                tour_planned_for_its_flight):
    """survey100 at 22 m/s (SITL's plane.parm as the scenario's [vehicle]), with the default config's 10 s of
    search before takeoff: the same as on SITL (``tests/sitl/test_scenarios_on_sitl.py``); measured 8907 m from
    the first TP to the last (11 moves), +0.0 % of its prediction, 57 TPs outside 15 m of the track (the polyline
    tour's prediction: 62-63). At 10x: beside other tests on 2 cores the same tour flown at 25x came out 2.7 %
    longer than alone (9146 m), its loop's lag still within the fast-forward check."""
    summary, h = await fly_honestly("tours/survey100", tmp_path, speedup=10.0, timeout_s=300.0)
    # The 20 % is asked of the tour planned: beside other tests in a clean-clone run the built-in simulator flew
    # it 2.9 % over (9155 m, at 10x), where alone it flies it +0.0 %; SITL's test asks it of the flight.
    tour_planned_for_its_flight(summary, h, bound="first_to_last_tp_m")
