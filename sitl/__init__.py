"""Simulated PX4-style vehicles speaking MAVLink 2 over UDP.

`Fleet` runs one vehicle per UAV of a scenario in one process; see docs/sitl.md and
docs/api.md. Names are imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl.fleet import Fleet, FleetOptions
    from sitl.vehicle import Vehicle, VehicleOptions

_WHERE = {"Fleet": "fleet", "FleetOptions": "fleet", "Vehicle": "vehicle",
          "VehicleOptions": "vehicle"}

__all__ = ["Fleet", "FleetOptions", "Vehicle", "VehicleOptions"]



def __getattr__(name: str) -> Any:  # PEP 562; mission_planner loads on the first lookup
    from mission_planner.lazy_exports import lookup  # (the pytest plugin stays light)
    return lookup(__name__, _WHERE, name)


def __dir__() -> list[str]:
    from mission_planner.lazy_exports import names
    return names(__name__, _WHERE)
