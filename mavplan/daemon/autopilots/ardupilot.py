"""ArduPilot (ArduCopter; ArduPlane where the same steps apply), docs/autopilots.md.

Missions hold a home placeholder at seq 0 and start with NAV_TAKEOFF (the flavour
`mavplan plan --autopilot ardupilot` writes). Copter is ready once GUIDED is accepted
(it needs a position estimate) and the pre-arm checks pass; it arms in GUIDED and starts
the mission with MAV_CMD_MISSION_START; plane arms in AUTO and takes off at once. A
mission uploaded while flying AUTO replaces the stored one in place and keeps the index;
ArduCopter then restarts the NEW mission's item at that index ("Auto mission changed,
restarted command"), and the agent makes the waypoint ahead current with
MAV_CMD_DO_SET_MISSION_CURRENT (MISSION_SET_CURRENT on older firmware), which starts that
item at once. Over a plain serial/UDP link (stream rates 0)
ArduCopter sends only HEARTBEAT and STATUSTEXT unasked, so the adapter requests SYS_STATUS
(pre-arm health), GPS_RAW_INT (fix) and MISSION_CURRENT (progress) itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from mavlink_bridge.dialect import mavlink
from mavplan.daemon.autopilots.base import AutopilotAdapter, NotReady, StartError
from mavplan.daemon.vehicle import VehicleLink, VehicleState

# ArduPilot custom modes (ArduCopter/mode.h, ArduPlane/mode.h)
COPTER_AUTO = 3
COPTER_GUIDED = 4
COPTER_RTL = 6
COPTER_LAND = 9
PLANE_AUTO = 10
PLANE_RTL = 11
MODE_RETRY_S = 1.0


class ArduPilotAdapter(AutopilotAdapter):
    flavour = "ardupilot"
    verify_before_flight = True   # a failed upload can leave a truncated, mixed mission
    requested_streams = (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
                         mavlink.MAVLINK_MSG_ID_MISSION_CURRENT)
    requested_interval_us = 500_000   # 2 Hz

    def __init__(self, plane: bool = False) -> None:
        self.plane = plane

    def wait_ready(self, link: VehicleLink, timeout: float, keep_alive: Callable[[], None],
                   stopped: Callable[[], bool]) -> None:
        """Copter: GUIDED first (refused until there is a position estimate), then the
        pre-arm bit, which reports the checks of the current mode (in the boot mode,
        STABILIZE, it can be healthy without GPS)."""
        end = time.monotonic() + timeout
        if not self.plane:
            while not stopped():
                result = link.command(mavlink.MAV_CMD_DO_SET_MODE,
                                      float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                      float(COPTER_GUIDED), timeout=2.0)
                if result == mavlink.MAV_RESULT_ACCEPTED:
                    break
                if time.monotonic() > end:
                    why = "no answer" if result is None else f"result {result}"
                    text = f": {link.state.status_text}" if link.state.status_text else ""
                    raise NotReady(f"not ready to arm after {timeout:g} s: mode GUIDED "
                                   f"refused ({why}){text}")
                retry = time.monotonic() + MODE_RETRY_S
                while time.monotonic() < retry and not stopped():
                    keep_alive()
        super().wait_ready(link, max(end - time.monotonic(), 0.0), keep_alive, stopped)

    def start(self, link: VehicleLink, timeout: float) -> None:
        custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.plane:
            self._set_mode(link, custom, PLANE_AUTO)
            self._arm(link, timeout)
            return
        self._set_mode(link, custom, COPTER_GUIDED)
        self._arm(link, timeout)
        result = link.command(mavlink.MAV_CMD_MISSION_START, 0.0, 0.0)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise StartError("MAV_CMD_MISSION_START refused" + (
                f" (result {result})" if result is not None else " (no answer)"))

    def arrived(self, st: VehicleState) -> bool:
        """Also: a plane that switched to RTL at the end of its mission."""
        return super().arrived(st) or (self.plane and st.was_armed
                                       and st.custom_mode == PLANE_RTL)


__all__ = ["ArduPilotAdapter"]
