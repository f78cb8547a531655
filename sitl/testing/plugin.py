"""The `mavplan` pytest plugin (entry point group pytest11): SITL fleets as fixtures.

Loaded by pytest whenever mavplan is installed; it imports nothing heavy until a test asks
for one of its fixtures. See docs/testing.md.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from sitl.testing.handle import SitlFleet

__all__ = ["mavplan_fleet", "mavplan_vehicle"]

FIXTURES = ("mavplan_fleet", "mavplan_vehicle")


def pytest_collection_finish(session: pytest.Session) -> None:
    """If a collected test uses a fleet, start the forkserver now: it imports the
    simulator while the first tests run."""
    if session.config.getoption("collectonly", False):
        return
    if any(set(FIXTURES) & set(getattr(it, "fixturenames", ())) for it in session.items):
        from sitl.testing.launch import warm_up

        warm_up()


def _factory(start: Callable[..., SitlFleet]) -> Iterator[Callable[..., SitlFleet]]:
    started: list[SitlFleet] = []

    def make(*args: Any, **kw: Any) -> SitlFleet:
        fleet = start(*args, **kw)
        started.append(fleet)
        return fleet

    try:
        yield make
    finally:
        errors = []
        for f in reversed(started):
            try:
                f.close()
            except Exception as exc:  # stop the others all the same
                errors.append(exc)
        if errors:
            raise errors[0]


@pytest.fixture
def mavplan_fleet() -> Iterator[Callable[..., SitlFleet]]:
    """Factory: ``mavplan_fleet("small", autopilot="px4", speedup=10.0,
    link={"loss": 0.2}, lockstep=False, sensor=True)`` starts a SITL fleet on free
    127.0.0.1 ports and returns a `sitl.testing.SitlFleet`; every fleet started is stopped
    at teardown, by PID, whatever the test's outcome."""
    from sitl.testing.launch import start_fleet

    yield from _factory(start_fleet)


@pytest.fixture
def mavplan_vehicle() -> Iterator[Callable[..., SitlFleet]]:
    """Factory: ``mavplan_vehicle(home=(lat, lon), altitude=20.0, speed=5.0, **fleet_kw)``
    starts one vehicle (UAV id 1) on a scenario made for it; stopped at teardown."""
    from sitl.testing.launch import start_vehicle

    yield from _factory(start_vehicle)
