"""Autopilot adapters: what differs between autopilot families, behind one interface.

The agent asks an adapter for the mission flavour to build (`mission_planner.mission_builder`
`autopilot=`), whether the vehicle is ready to arm, how to arm and start the mission (the
take-off is the mission's first item), how to make an item current after an in-flight
swap, and whether the vehicle has arrived. `adapter_for` picks one per vehicle from the
`autopilot` field of its HEARTBEAT (`--autopilot auto`). See docs/autopilots.md.
"""

from __future__ import annotations

from mavlink_bridge.dialect import mavlink
from mavplan.daemon.autopilots.ardupilot import ArduPilotAdapter
from mavplan.daemon.autopilots.base import AutopilotAdapter, NotReady, StartError
from mavplan.daemon.autopilots.px4 import Px4Adapter
from mavplan.daemon.vehicle import VehicleState

AUTOPILOT_CHOICES = ("auto", "px4", "ardupilot")


def adapter_for(choice: str, state: VehicleState) -> AutopilotAdapter:
    """The adapter for `choice` ("px4", "ardupilot", or "auto": from the HEARTBEAT).

    Raises
    ------
    ValueError
        `choice` is not one of AUTOPILOT_CHOICES.
    """
    if choice not in AUTOPILOT_CHOICES:
        raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOT_CHOICES)}, "
                         f"got {choice!r}")
    if choice == "auto":
        choice = ("ardupilot" if state.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
                  else "px4")
    if choice == "ardupilot":
        return ArduPilotAdapter(plane=state.mav_type == mavlink.MAV_TYPE_FIXED_WING)
    return Px4Adapter()


__all__ = ["AUTOPILOT_CHOICES", "ArduPilotAdapter", "AutopilotAdapter", "NotReady",
           "Px4Adapter", "StartError", "adapter_for"]
