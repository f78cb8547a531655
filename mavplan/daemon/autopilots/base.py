"""The interface of an autopilot adapter, and what every family shares."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.mission_client import MissionError, MissionTransferError
from mavplan.daemon.vehicle import VehicleLink, VehicleState

ARM_RETRY_S = 1.0


class StartError(Exception):
    """The vehicle would not arm or start its mission."""


class NotReady(StartError):
    """The vehicle did not become ready to arm in time."""


MODE_TIMEOUT_S = 15.0


class AutopilotAdapter(ABC):
    """What the agent needs from one autopilot family."""

    flavour: str = ""
    """Mission flavour for build_mission (`mavplan plan --autopilot`)."""
    marks_current: bool = False
    """An in-flight upload names the item to fly to (MISSION_ITEM_INT current = 1)."""
    verify_before_flight: bool = False
    """Download the first mission and compare its stored form before arming."""
    requested_streams: tuple[int, ...] = ()
    """Message ids the vehicle sends only when asked (SET_MESSAGE_INTERVAL)."""
    requested_interval_us: int = 500_000

    # ------------------------------------------------------------------ telemetry

    def request_telemetry(self, link: VehicleLink) -> None:
        """Ask for the status messages readiness and progress need but the vehicle does
        not stream by itself; a refusal is not fatal (the agent goes on with what it
        hears)."""
        for msg_id in self.requested_streams:
            link.set_message_interval(msg_id, self.requested_interval_us)

    # ------------------------------------------------------------------ readiness

    def not_ready(self, st: VehicleState) -> str | None:
        """Why the vehicle cannot arm yet (None: ready). From SYS_STATUS pre-arm health
        (when the vehicle reports the bit) and the GPS fix (when it reports one)."""
        if not st.heard:
            return "no HEARTBEAT"
        prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        if (st.sensors_present is not None and st.sensors_present & prearm
                and not (st.sensors_health or 0) & prearm):
            return "pre-arm checks failing" + (f" ({st.status_text})" if st.status_text
                                               else "")
        if st.gps_fix is not None and st.gps_fix < mavlink.GPS_FIX_TYPE_3D_FIX:
            return f"no 3D GPS fix (fix type {st.gps_fix})"
        return None

    def wait_ready(self, link: VehicleLink, timeout: float, keep_alive: Callable[[], None],
                   stopped: Callable[[], bool]) -> None:
        """Until ready to arm; NotReady naming the reason after `timeout` seconds."""
        end = time.monotonic() + timeout
        while not stopped():
            reason = self.not_ready(link.state)
            if reason is None:
                return
            if time.monotonic() > end:
                raise NotReady(f"not ready to arm after {timeout:g} s: {reason}")
            keep_alive()   # reads the vehicle (and the swarm) for a moment

    @staticmethod
    def retry_upload_later(exc: MissionError) -> bool:
        """An upload refused because mission storage is not ready yet (ArduPilot answers
        NO_SPACE right after boot): try again later rather than count a failure."""
        return (isinstance(exc, MissionTransferError)
                and exc.result == mavlink.MAV_MISSION_NO_SPACE)

    # ------------------------------------------------------------------ flying

    @abstractmethod
    def start(self, link: VehicleLink, timeout: float) -> None:
        """Arm and start the uploaded mission (its first item takes off); StartError."""

    def arrived(self, st: VehicleState) -> bool:
        """The vehicle says it finished the mission: MISSION_CURRENT's mission_state, or
        disarmed after having flown (a landing ending)."""
        return (st.mission_state == mavlink.MISSION_STATE_COMPLETE
                or (st.was_armed and not st.armed))

    def set_current(self, link: VehicleLink, seq: int) -> None:
        """After an in-flight swap: fly to item `seq` of the new mission (MissionError)."""
        link.client.set_current(seq)

    # ------------------------------------------------------------------ helpers

    @staticmethod
    def _arm(link: VehicleLink, timeout: float) -> None:
        """Arm, retrying a refusal until `timeout` (some checks settle after the fix)."""
        end = time.monotonic() + timeout
        result: int | None = None
        while time.monotonic() < end:
            result = link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout=2.0)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return
            time.sleep(ARM_RETRY_S)
        raise StartError("vehicle refused to arm" + (
            f" ({_result_name(result)})" if result is not None else " (no answer)")
            + (f": {link.state.status_text}" if link.state.status_text else ""))

    @staticmethod
    def _set_mode(link: VehicleLink, base_mode: int, custom: float, sub: float = 0.0) -> None:
        # a lossy link may eat many tries (at 50% loss each way one in four gets through):
        # keep retrying for longer than one command's usual 5 s before calling it refused
        result = link.command(mavlink.MAV_CMD_DO_SET_MODE, float(base_mode), custom, sub,
                              timeout=MODE_TIMEOUT_S)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise StartError(f"mode change to {custom:g}/{sub:g} refused"
                             + (f" ({_result_name(result)})" if result is not None
                                else " (no answer)"))


def _result_name(result: int | None) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result) if result is not None else None
    return str(entry.name) if entry is not None else str(result)


__all__ = ["AutopilotAdapter", "NotReady", "StartError"]
