"""Scenario files: the shipped ones load and show the sensor pattern they are built for; bad ones
are refused with the file and key named."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from pathguard.configuration import LidarConfig
from pathguard.errors import ScenarioError
from pathguard.sim.lidar import Pose, SimLidar
from pathguard.sim.scenario import SCENARIO_DIR, load_scenario

SHIPPED = sorted(SCENARIO_DIR.glob("*.toml"))
BITS = ("left", "right", "up", "down", "head")


def first_pattern(path: Path) -> str:
    """Fly the expected leg straight and level; the blocked bits when the head first blocks."""
    sc = load_scenario(path)
    cfg = LidarConfig()
    lidar = SimLidar(sc.make_world(), lambda: None, cfg)
    points = [(0.0, 0.0, sc.mission.cruise_alt_m), *sc.tp_enu()]
    leg = sc.expect.leg or (0, 1)
    a, b = points[leg[0]], points[leg[1]]
    heading = math.degrees(math.atan2(b[0] - a[0], b[1] - a[1]))
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    for k in range(int(length / 0.25)):
        s = k * 0.25 / length
        pose = Pose(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), sc.mission.cruise_alt_m, 0.0, 0.0, heading)
        ranges = lidar.scan(pose)
        if ranges["head"] is not None and ranges["head"] < cfg.block_range_m:
            return "".join("1" if ranges[n] is not None and ranges[n] < cfg.block_range_m else "0" for n in BITS)
    return "00000"


def test_required_scenarios_are_shipped():
    """figure6 and the six pattern scenarios are in config/scenarios/."""
    names = {p.stem for p in SHIPPED}
    assert set() == {"figure6", "no_obstacle", "left_turn", "right_turn", "climb", "two_obstacles",
                     "last_leg"} - names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenario_shows_its_pattern(path):
    """The five-direction sensor sees the pattern the scenario's [expect] states."""
    assert load_scenario(path).expect.pattern == first_pattern(path)


def test_figure6_loop_and_nearest_tp():
    """Figure 6: 11 TPs round a loop; from the detection point TP 11 is the nearest TP other than TP 1.
    The aircraft takes off facing away from the first leg (ArduPlane's takeoff run is no leg at cruise)."""
    sc = load_scenario(SCENARIO_DIR / "figure6.toml")
    tps = sc.tp_enu()
    assert 11 == len(tps)
    tower = sc.make_world().obstacles[0]
    u = (tps[0][0] / math.hypot(*tps[0][:2]), tps[0][1] / math.hypot(*tps[0][:2]))
    along = math.hypot(tower.e_m, tower.n_m) - tower.radius_m - 20.0
    p = (u[0] * along, u[1] * along)
    others = {i: math.hypot(t[0] - p[0], t[1] - p[1]) for i, t in enumerate(tps, start=1) if i != 1}
    assert 11 == min(others, key=others.get)
    leg_deg = math.degrees(math.atan2(tps[0][0], tps[0][1]))
    assert 180.0 == round((sc.initial_heading_deg() - leg_deg) % 360.0)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


BASE = '[[tp]]\ne_m = 0.0\nn_m = 100.0\n'


@pytest.mark.parametrize(("text", "where"), [
    (BASE + '[[obstacle]]\nkind = "cylinder"\ne_m = 1.0\nn_m = 2.0\nradius_m = -3.0\ntop_m = 5.0\n',
     "obstacle[0].radius_m"),
    (BASE + '[[obstacle]]\nkind = "cylinder"\ne_m = 1.0\nn_m = 2.0\nradius_m = 3.0\n', "obstacle[0].top_m"),
    (BASE + '[[obstacle]]\nkind = "cone"\ne_m = 1.0\nn_m = 2.0\n', "obstacle[0].kind"),
    (BASE + '[[obstacle]]\nkind = "box"\ne_m = 1.0\nn_m = 2.0\nsize_e_m = 1.0\nsize_n_m = 1.0\ntop_m = 0.0\n',
     "obstacle[0].top_m"),
    (BASE + '[[fault]]\nkind = "link_drop"\nat_s = 3.0\n', "fault[0].duration_s"),
    (BASE + '[[fault]]\nkind = "mode_override"\nat_s = 3.0\nmode = "FBWX"\n', "fault[0].mode"),
    (BASE + '[[fault]]\nkind = "upload_reject"\n', "fault[0].at_s"),
    (BASE + '[[fault]]\nkind = "link_dorp"\nat_s = 1.0\nduration_s = 1.0\n', "fault[0].kind"),
    (BASE + '[vehicle]\ncruise_m_s = 30.0\n', "vehicle.cruise_m_s"),
    (BASE + '[vehicle]\nparams = { NOT_A_PARAM = 1 }\n', "vehicle.params.NOT_A_PARAM"),
    (BASE + '[home]\nlat_deg = 91.0\n', "home.lat_deg"),
    (BASE + '[wind]\nspeed = 3.0\n', "wind.speed"),
    ('[[tp]]\ne_m = 0.0\n', "tp[0].n_m"),
    ('name = "x"\n', "tp"),
    (BASE + '[mission]\nfile = "missing.plan"\n', "mission.file"),
])
def test_bad_scenario_names_file_and_key(tmp_path, text, where):
    """Every validation error names the file and the key path."""
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert (str(path), where) == (str(err.value.source), err.value.where)


def test_not_toml_names_the_file(tmp_path):
    """A file that is not TOML is a ScenarioError naming the file."""
    path = write(tmp_path, "[[tp]\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(path) == str(err.value.source)


def test_faults_parse(tmp_path):
    """[[fault]] entries keep kind, time or trigger, and their own fields."""
    sc = load_scenario(write(tmp_path, BASE + '[[fault]]\nkind = "mode_override"\ntrigger = "first_reroute"\n'
                                              'mode = "FBWA"\n[[fault]]\nkind = "upload_reject"\nat_s = 5.0\nseq = 2\n'
                                              'result = "timeout"\n'))
    assert [("mode_override", None, "first_reroute", 5), ("upload_reject", 5.0, None, None)] == [
        (f.kind, f.at_s, f.trigger, f.mode_number) for f in sc.faults]
