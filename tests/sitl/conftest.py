from __future__ import annotations

from collections.abc import Iterator

import pytest

from mission_planner.scenario import Scenario, load_scenario
from sitl.fleet import Fleet, FleetOptions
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
def fleet(small: Scenario, gcs: Gcs) -> Iterator[Fleet]:
    """Vehicle 1 of `small` talks to the test's GCS; the others send nowhere (port 9)."""
    n = len(small.fleet.uavs)
    f = Fleet(small, FleetOptions(speedup=5.0, local_ports=(0,) * n,
                                  remote_ports=(gcs.port,) + (9,) * (n - 1),
                                  telemetry_cap_hz=2.0))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    f.start()
    yield f
    f.stop()
