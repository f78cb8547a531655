"""Imported once by the fixtures' forkserver, before it forks any fleet: the simulator's
modules, and the georeferences of the bundled scenarios and of the default one-vehicle
scenario (pyproj needs about 0.1 s to build one). Each fleet is a fork of this process and
inherits them, so a fleet on those grids starts without paying for them."""

from __future__ import annotations

import contextlib

import sitl.testing.child  # noqa: F401  (the code every fleet runs)
from mission_planner.errors import ScenarioError
from mission_planner.geodesy import georef_for
from mission_planner.scenario import bundled_names, load_scenario
from sitl.testing import spec
from sitl.testing.launch import DEFAULT_HOME


def _warm() -> None:
    grids = [spec.vehicle_scenario("preload", DEFAULT_HOME, 20.0, 5.0).grid]
    for name in bundled_names():
        with contextlib.suppress(ScenarioError):
            grids.append(load_scenario(name).grid)
    for g in grids:
        georef_for(g)


_warm()
