"""SITL fleets for other projects' tests: the `mavplan` pytest plugin and what it returns.

``start_fleet`` / ``start_vehicle`` work outside pytest too (use the result as a context
manager). docs/testing.md explains the fixtures; sitl/testing/launch.py why each fleet is a
forkserver child process. Names are imported on first use, so that loading the plugin
(every pytest run where mavplan is installed) costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl.testing.handle import LinkReport, SitlFleet, VehicleState
    from sitl.testing.launch import start_fleet, start_vehicle
    from sitl.testing.spec import FixtureArgumentError

__all__ = ["FixtureArgumentError", "LinkReport", "SitlFleet", "VehicleState", "start_fleet",
           "start_vehicle"]

_WHERE = {"FixtureArgumentError": "spec", "LinkReport": "handle", "SitlFleet": "handle",
          "VehicleState": "handle", "start_fleet": "launch", "start_vehicle": "launch"}


def __getattr__(name: str) -> Any:  # PEP 562; mission_planner loads on the first lookup
    from mission_planner.lazy_exports import lookup  # (the pytest plugin stays light)
    return lookup(__name__, _WHERE, name)
