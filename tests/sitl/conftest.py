"""The SITL tests' fixtures: `fleet` comes from the mavplan pytest plugin (the vehicles in
their own process, as other projects' tests get them, docs/testing.md); `inproc_fleet` is
an in-process Fleet for the tests that read a vehicle's internal counters."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from mission_planner.scenario import Scenario, load_scenario
from sitl.fleet import Fleet, FleetOptions
from sitl.testing import SitlFleet
from tests.sitl.helpers import Gcs


@pytest.fixture(scope="session")
def small() -> Scenario:
    return load_scenario("small")


@pytest.fixture
def gcs() -> Iterator[Gcs]:
    g = Gcs()
    yield g
    g.close()


@pytest.fixture
def fleet(mavplan_fleet: Callable[..., SitlFleet], gcs: Gcs) -> SitlFleet:
    """`small` in a SITL process; vehicle 1 talks to the test's GCS."""
    f = mavplan_fleet("small", speedup=5.0, telemetry_cap_hz=2.0)
    gcs.rebind(f.ports[0])
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    return f


@pytest.fixture
def inproc_fleet(small: Scenario, gcs: Gcs) -> Iterator[Fleet]:
    """Vehicle 1 of `small` talks to the test's GCS; the others send nowhere (port 9)."""
    n = len(small.fleet.uavs)
    f = Fleet(small, FleetOptions(speedup=5.0, local_ports=(0,) * n,
                                  remote_ports=(gcs.port,) + (9,) * (n - 1),
                                  telemetry_cap_hz=2.0))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    f.start()
    yield f
    f.stop()
