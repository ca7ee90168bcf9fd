"""Resource bounds: a long flight at 5000 LIDAR readings/s keeps memory and every queue flat."""

from __future__ import annotations

from pathguard.bench.faults import resource_run
from pathguard.configuration import load_config


async def test_five_thousand_readings_per_second_for_three_minutes_stays_flat():
    """Three simulated minutes at 5000 readings/s: RSS grows little, tasks and callbacks stay bounded
    (`pathguard bench faults` measures ten)."""
    out = await resource_run(load_config(), speedup=15.0, sim_minutes=3.0)
    assert out["simulated_s"] >= 175.0
    assert out["readings_per_sim_s"] > 2500.0  # the reader kept up with most of them
    assert out["rss_growth_kib"] < 64 * 1024  # generous: the measured growth is in the bench
    samples = out["samples"]
    assert max(s["tasks"] for s in samples) < 80
    assert max(s["mavsdk_callbacks"] for s in samples) < 200
    assert max(s["statustexts"] for s in samples) <= 100
    assert max(s["obstacles"] for s in samples) == 0
