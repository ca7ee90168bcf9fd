"""Mission items for ArduPlane and the field-by-field comparison of a read-back."""

from __future__ import annotations

import pytest

from pathguard.configuration import MissionConfig
from pathguard.geodesy import LocalFrame
from pathguard.link.missions import (
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    build_mission_items,
    compare_missions,
    copy_items,
)

FRAME = LocalFrame(-35.363261, 149.165230, 584.0)


def test_layout_is_placeholder_takeoff_waypoints_rtl() -> None:
    """A route becomes Home placeholder, NAV_TAKEOFF at 1, one waypoint per point, then RTL."""
    items = build_mission_items([(100.0, 0.0), (0.0, 100.0)], MissionConfig(), FRAME)
    assert [0, 1, 2, 3, 4] == [it.seq for it in items]
    assert [MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_WAYPOINT,
            MAV_CMD_NAV_RETURN_TO_LAUNCH] == [it.command for it in items]
    assert [1, 0, 0, 0, 0] == [it.current for it in items]
    assert 30.0 == items[1].z
    assert [15.0, 15.0] == [items[2].param2, items[3].param2]
    assert [50.0, 50.0] == [items[2].z, items[3].z]


def test_enu_points_land_where_the_frame_says() -> None:
    """ENU metres are converted through the frame to 1e7-degree integers (round trip under 2 cm)."""
    items = build_mission_items([(250.0, -120.0, 80.0)], MissionConfig(takeoff=False), FRAME)
    e, n, _ = FRAME.to_enu(items[1].x / 1e7, items[1].y / 1e7)
    assert abs(250.0 - e) < 0.02
    assert abs(-120.0 - n) < 0.02
    assert 80.0 == items[1].z


def test_latlon_route_with_home_waypoint_at_the_end() -> None:
    """return_home='waypoint' ends at Home at cruise altitude instead of NAV_RETURN_TO_LAUNCH."""
    cfg = MissionConfig(takeoff=False, return_home="waypoint", cruise_alt_m=70.0)
    items = build_mission_items([(-35.36, 149.16)], cfg, home=(-35.363261, 149.16523))
    assert (MAV_CMD_NAV_WAYPOINT, -353632610, 1491652300, 70.0) == (
        items[-1].command, items[-1].x, items[-1].y, items[-1].z)
    assert 3 == len(items)


def test_acceptance_radius_is_stored_as_arduplane_keeps_it() -> None:
    """ArduPlane keeps the acceptance radius as whole metres up to 255, so that is what is sent."""
    items = build_mission_items([(0.0, 10.0)], MissionConfig(acceptance_radius_m=400.0), FRAME)
    assert 255.0 == items[2].param2


def test_a_waypoint_of_its_own_radius_carries_it_and_the_rest_the_missions() -> None:
    """The flight search's wider acceptance radius goes on the TP waypoints it was chosen for; Home passes,
    detours and the final Home waypoint keep the mission's."""
    cfg = MissionConfig(return_home="waypoint", acceptance_radius_m=15.0)
    items = build_mission_items([(0.0, 0.0), (100.0, 0.0), (0.0, 100.0)], cfg, FRAME, accept_m=[None, 30.0, 29.6])
    assert [15.0, 30.0, 30.0, 15.0] == [it.param2 for it in items[2:]]
    with pytest.raises(ValueError, match="one radius per route point"):
        build_mission_items([(0.0, 0.0), (100.0, 0.0)], cfg, FRAME, accept_m=[30.0])


def test_waypoint_home_needs_a_home() -> None:
    """A final Home waypoint without a frame or home is a clear error."""
    with pytest.raises(ValueError, match="needs Home"):
        build_mission_items([(-35.36, 149.16)], MissionConfig(return_home="waypoint"))


def test_identical_missions_compare_equal_except_home() -> None:
    """Item 0 (replaced by Home) and ``current`` are not compared; nothing else differs."""
    sent = build_mission_items([(10.0, 10.0), (20.0, 0.0)], MissionConfig(), FRAME)
    got = list(copy_items(sent))
    got[0].x, got[0].z, got[0].frame = 1, 584.0, 0
    got[2].current = 1
    assert [] == compare_missions(sent, got)


def test_one_changed_field_is_reported_with_item_and_field() -> None:
    """A latitude off by one unit of 1e-7 degree is a mismatch naming item and field."""
    sent = build_mission_items([(10.0, 10.0), (20.0, 0.0)], MissionConfig(), FRAME)
    got = list(copy_items(sent))
    got[3].x += 1
    diffs = compare_missions(sent, got)
    assert [(3, "x")] == [(d.seq, d.field) for d in diffs]
    assert "item 3 x" in str(diffs[0])


def test_missing_items_are_a_count_mismatch() -> None:
    """A read-back with fewer items reports the count."""
    sent = build_mission_items([(10.0, 10.0), (20.0, 0.0)], MissionConfig(), FRAME)
    diffs = compare_missions(sent, copy_items(sent[:3]))
    assert [("count", 5, 3)] == [(d.field, d.expected, d.actual) for d in diffs]


def test_frame_aliases_and_centimetre_altitudes_are_equal() -> None:
    """Frame 6 reads as 3, and altitudes within ArduPilot's centimetre storage are equal."""
    sent = build_mission_items([(10.0, 10.0)], MissionConfig(), FRAME)
    got = list(copy_items(sent))
    got[2].frame = 6
    got[2].z = sent[2].z + 0.004
    assert [] == compare_missions(sent, got)
    got[2].z = sent[2].z + 0.05
    assert [(2, "z")] == [(d.seq, d.field) for d in compare_missions(sent, got)]
