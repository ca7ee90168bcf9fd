"""Test helpers shipped as public API (like ``structlog.testing``).

``SimHarness`` starts the built-in simulator and the unchanged daemon for a scenario and lets a
test await what happens::

    from pathguard.testing import SimHarness

    async with SimHarness("figure6", speedup=25) as h:
        reroute = await h.wait_for("reroute", timeout=30)
        assert await h.finished()
        assert h.summary()["completed"]

``NotifyListener`` is systemd's end of ``$NOTIFY_SOCKET`` for tests of ``pathguard run``.
"""

from pathguard.testing.harness import SimHarness
from pathguard.testing.notify import NotifyListener

__all__ = ["NotifyListener", "SimHarness"]
