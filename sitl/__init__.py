"""Simulated PX4-style vehicles speaking MAVLink 2 over UDP.

`Fleet` runs one vehicle per UAV of a scenario in one process; see docs/sitl.md and
docs/api.md. Names are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl.fleet import Fleet, FleetOptions
    from sitl.vehicle import Vehicle, VehicleOptions

_WHERE = {"Fleet": "fleet", "FleetOptions": "fleet", "Vehicle": "vehicle",
          "VehicleOptions": "vehicle"}

__all__ = ["Fleet", "FleetOptions", "Vehicle", "VehicleOptions"]



def __getattr__(name: str) -> Any:  # PEP 562: import on first use (the plugin stays light)
    sub = _WHERE.get(name)
    if sub is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{sub}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
