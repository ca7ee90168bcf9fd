"""Never outrun the sensor: an aircraft whose cruise the LIDAR cannot protect is flown slower."""

from __future__ import annotations

import asyncio
from dataclasses import replace

from pathguard.aircraft import Aircraft
from pathguard.sim.scenario import load_scenario
from pathguard.testing import SimHarness

SPEEDUP = 25.0
# The slowed flight's clearance depends on how soon the reflex's commands take effect: each MAVLink round trip
# is wall milliseconds, so 25 times longer in flight time at 25x. Loaded by the suite's two workers, the turn
# began 0.3-0.8 s after the decision and GUIDED's return to cruise lasted up to 1.4 s (3 m of clearance, not 14).
SLOWED_SPEEDUP = 10.0


async def test_a_fast_aircraft_is_slowed_to_what_the_sensor_allows_and_restored_at_the_end(tmp_path):
    """At 18 m/s cruise a 40 m LIDAR cannot give a 45-degree turn room, so the flight is limited to the
    speed whose turn fits (sent again after each mode change), flown at it, and cruise is restored."""
    base = load_scenario("figure6")
    scenario = replace(base, vehicle=replace(base.vehicle, cruise_m_s=18.0, airspeed_max_m_s=22.0,
                                             airspeed_min_m_s=9.0))
    async with SimHarness(scenario, speedup=SLOWED_SPEEDUP, out_dir=tmp_path) as h:
        first = await h.wait_for("speed_limit", timeout=60)
        await asyncio.sleep(25.0 / SLOWED_SPEEDUP)  # TECS settles on the new airspeed
        assert abs(first["airspeed_m_s"] - h.sim.truth.airspeed_m_s) < 0.5
        assert await h.finished(timeout=150)
        summary = h.write_report()
        plan = h.of_kind("speed_plan")[0]
        aircraft = Aircraft(bank_limit_deg=45.0, airspeed_cruise_m_s=18.0, airspeed_min_m_s=9.0, airspeed_max_m_s=22.0,
                            navl1_period_s=scenario.vehicle.navl1_period_s)  # as read from the autopilot
        expected = aircraft.max_speed_for_range(0.95 * 40.0, 15.0)
        assert int(expected * 10) / 10 == plan["target_m_s"]
        assert aircraft.avoid_distance_m(18.0, 15.0) > 40.0
        modes = [e["mode"] for e in h.of_kind("speed_limit")]
        assert "AUTO" == modes[0] and "GUIDED" in modes  # again after the reflex's mode change
        await h.wait_for("speed_restored", timeout=10)
    assert (True, 0) == (summary["completed"], summary["collisions"])
    assert summary["min_clearance_m"] >= 5.0  # seen: 8.0 m (the L1 turn to the temporary TP is not a full-bank one)


async def test_a_tailwind_leg_is_flown_slower_and_cruise_comes_back_into_wind(tmp_path):
    """A 10 m/s aircraft that the sensor protects in still air, in 3.5 m/s from the south: the leg north
    runs 13.5 m/s over the ground, more than a 40 m LIDAR gives a turn room for. The governor lowers the
    airspeed there until the groundspeed fits, and gives cruise back on the leg south into the wind."""
    from pathguard.sim.scenario import WindSpec

    base = load_scenario("no_obstacle")
    scenario = replace(base, wind=WindSpec(speed_m_s=3.5, from_deg=180.0))
    async with SimHarness(scenario, speedup=SPEEDUP, out_dir=tmp_path) as h:
        await h.wait_for("speed_limit", timeout=60, predicate=lambda e: e["airspeed_m_s"] < 9.0)
        # half way up the leg to TP 1 (item 4, after the takeoff's turn back over Home): its speed long gone
        while not (h.sim.truth.mission_current == 4 and h.sim.truth.n_m > 200.0):
            await asyncio.sleep(0.02)
        truth, limited = h.sim.truth, h.of_kind("speed_limit")[-1]
        assert limited["airspeed_m_s"] < 9.0 and limited["tailwind_m_s"] > 2.5, limited
        assert abs(limited["airspeed_m_s"] - truth.airspeed_m_s) < 0.6
        plan = h.of_kind("speed_plan")[0]
        assert plan["target_m_s"] is None  # in still air cruise is safe: only the wind limits
        assert truth.groundspeed_m_s < plan["allowed_m_s"] + 0.8
        # cruise given back after the leg north (the takeoff's full-throttle run has its own limits before it)
        restored = await h.wait_for("speed_limit", timeout=60,
                                    predicate=lambda e: e["airspeed_m_s"] >= 10.0 and e["t_s"] > limited["t_s"])
        assert restored["tailwind_m_s"] < 1.0
        assert await h.finished(timeout=120)
        summary = h.write_report()
    assert (True, 0) == (summary["completed"], summary["collisions"])


async def test_the_takeoff_climb_holds_the_airspeed_asked_where_an_airspeed_sensor_lets_it(tmp_path):
    """NAV_TAKEOFF climbs at full throttle (SITL's airframe: ~20 m/s still, 10 s past TKOFF_LVL_ALT) unless
    TKOFF_OPTIONS bit 0 lets TECS hold the airspeed asked: pathguard sets it before the mission, and the climb-out
    slows to cruise sooner. Without an airspeed sensor (ARSPD_USE 0) the bit does nothing: it is left, and told."""
    def climb_out_m_s(h: SimHarness) -> float:  # groundspeed 10 s past 10 m (fidelity's climb_out_m_s)
        samples = [(t, alt, gs) for t, _e, _n, alt, _roll, gs in h.flight.samples]
        up = next(t for t, alt, _ in samples if alt >= 10.0)
        return next(gs for t, _, gs in samples if t >= up + 10.0)

    base = load_scenario("no_obstacle")
    runs = {}
    for name, params in (("held", {}), ("no_sensor", {"ARSPD_USE": 0.0})):
        scenario = replace(base, vehicle=replace(base.vehicle, params=params))
        async with SimHarness(scenario, speedup=SPEEDUP, out_dir=tmp_path / name) as h:
            told = await h.wait_for("takeoff_throttle", timeout=60)
            await h.wait_for("tp_reached", timeout=60)
            runs[name] = (told, h.sim.params["TKOFF_OPTIONS"], climb_out_m_s(h))
    (held, held_bit, held_m_s), (bare, bare_bit, bare_m_s) = runs["held"], runs["no_sensor"]
    assert (True, True, 1.0) == (held["tecs"], held["set_by_pathguard"], held_bit), held
    assert (False, False, 0.0) == (bare["tecs"], bare["set_by_pathguard"], bare_bit), bare
    assert "ARSPD_USE 0" in bare["text"]
    # seen: 15.4 against 20.6 m/s
    assert held_m_s < bare_m_s - 3.0, (held_m_s, bare_m_s)
