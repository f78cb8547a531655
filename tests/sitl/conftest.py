from __future__ import annotations

from collections.abc import Iterator

import pytest

from mission_planner.scenario import Scenario, load_scenario
from tests.sitl.helpers import Gcs


@pytest.fixture(scope="session")
def small() -> Scenario:
    return load_scenario("small")


@pytest.fixture
def gcs() -> Iterator[Gcs]:
    g = Gcs()
    yield g
    g.close()
