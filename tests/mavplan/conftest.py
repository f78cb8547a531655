"""Fixtures of the mission-loop tests: a SITL + daemon loop on free loopback ports."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.mavplan.loop_helpers import Loop


@pytest.fixture
def loop(tmp_path: Path) -> Iterator[Loop]:
    """The `small` scenario's three vehicles and their daemon, stopped by PID at teardown."""
    lp = Loop("small", tmp_path, n=3)
    yield lp
    lp.close()
