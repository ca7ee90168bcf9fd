"""A real systemd-style notify socket (pathguard.testing.NotifyListener), by path and by abstract name."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from pathguard.testing import NotifyListener


@pytest.fixture(params=["path", "abstract"])
def notify_socket(request: pytest.FixtureRequest) -> Iterator[NotifyListener]:
    s = NotifyListener(abstract=request.param == "abstract")
    yield s
    s.close()


@pytest.fixture
def path_socket() -> Iterator[NotifyListener]:
    s = NotifyListener(abstract=False)
    yield s
    s.close()
