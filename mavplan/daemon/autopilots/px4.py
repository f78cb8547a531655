"""PX4: the mission flies in AUTO.MISSION; its NAV_TAKEOFF takes off (docs/autopilots.md)."""

from __future__ import annotations

from mavlink_bridge.dialect import mavlink
from mavplan.daemon.autopilots.base import AutopilotAdapter
from mavplan.daemon.vehicle import VehicleLink

# PX4 custom mode: main mode in bits 16..23, sub mode in bits 24..31 (px4_custom_mode.h)
PX4_MAIN_AUTO = 4
PX4_SUB_MISSION = 4


class Px4Adapter(AutopilotAdapter):
    flavour = "px4"
    # PX4 swaps atomically and flies the new mission's current item at once: the item
    # marked current in the upload, else the old index (which may lie behind)
    marks_current = True

    def start(self, link: VehicleLink, timeout: float) -> None:
        """Arm, then AUTO.MISSION (PX4 takes off with the mission's NAV_TAKEOFF)."""
        self._arm(link, timeout)
        self._set_mode(link, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                       | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, PX4_MAIN_AUTO, PX4_SUB_MISSION)


__all__ = ["Px4Adapter"]
