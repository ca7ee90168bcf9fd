"""Test helpers shipped as public API (like ``structlog.testing``).

``SimHarness`` starts the built-in simulator and the unchanged daemon for a scenario and lets a
test await what happens::

    from pathguard.testing import SimHarness

    async with SimHarness("figure6", speedup=25) as h:
        reroute = await h.wait_for("reroute", timeout=30)
        assert await h.finished()
        assert h.summary()["completed"]

``ArduPlaneSitl`` runs ArduPilot's own ArduPlane SITL as a managed process (its own directory,
instance and ports, fresh parameters, a Home and heading, a speedup; always ended by pid)::

    async with ArduPlaneSitl.for_scenario(load_scenario("figure6"), speedup=5) as sitl:
        async with SimHarness("figure6", speedup=5, autopilot_url=sitl.url) as h: ...

``NotifyListener`` is systemd's end of ``$NOTIFY_SOCKET`` for tests of ``pathguard run``.
"""

from pathguard.service.sim_flight import slower_speedups
from pathguard.sim.sitl import ArduPlaneSitl, SitlError, find_sitl_binary
from pathguard.testing.harness import SimHarness, fly_honestly
from pathguard.testing.mavlink_tap import MavlinkTap
from pathguard.testing.notify import NotifyListener

__all__ = ["ArduPlaneSitl", "MavlinkTap", "NotifyListener", "SimHarness", "SitlError", "find_sitl_binary",
           "fly_honestly", "slower_speedups"]
