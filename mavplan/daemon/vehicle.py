"""The agent's link to its vehicle: what the vehicle says about itself, and commands.

Any pymavlink connection string (udpin:, udpout:, tcp:, a serial device). The vehicle's
system id is learned from the first HEARTBEAT of an autopilot component on the link (it
need not be the UAV id + 1); the agent then speaks as the companion computer of that
system (MAV_COMP_ID_ONBOARD_COMPUTER). Every received frame can go to a telemetry log.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavlink_bridge.connection import MavConnection, open_connection
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.mission_client import MissionClient
from mavlink_bridge.signing import SigningConfig
from mavplan.daemon.tracker import TimeRate

log = logging.getLogger(__name__)

HEARTBEAT_LOST_S = 3.0
MAX_STRETCH = 10.0   # a slow vehicle clock stretches the HEARTBEAT deadline at most this much
REBOOT_BACKSTEP_S = 1.0     # the vehicle's boot time went back this far: it restarted
COMMAND_RETRY_S = 0.5


class TlogWriter:
    """MAVLink telemetry log as pymavlink writes it: 8-byte big-endian usec, then the frame."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "ab")  # noqa: SIM115 - held open

    def write(self, frame: bytes) -> None:
        usec = int(time.time() * 1e6)
        self._fh.write(usec.to_bytes(8, "big") + frame)

    def close(self) -> None:
        self._fh.close()


@dataclass
class VehicleState:
    """The latest of what the vehicle reported (HEARTBEAT, SYS_STATUS, GPS, position)."""

    sysid: int | None = None
    autopilot: int | None = None          # MAV_AUTOPILOT of its HEARTBEAT
    mav_type: int | None = None           # MAV_TYPE
    last_heartbeat: float = 0.0
    armed: bool = False
    was_armed: bool = False
    custom_mode: int = 0
    system_status: int = 0
    mission_state: int = 0
    mission_seq: int = -1
    sensors_present: int | None = None
    sensors_health: int | None = None
    gps_fix: int | None = None
    position_e7: tuple[int, int] | None = None
    position_time_s: float | None = None  # vehicle boot time of the last position
    status_text: str = ""
    boots: int = 0
    """Restarts seen (its boot time went backwards) since the link opened."""

    @property
    def heard(self) -> bool:
        return self.last_heartbeat > 0.0


def heartbeat_lost(gap_s: float, rate: float) -> bool:
    """A HEARTBEAT gap of gap_s wall seconds means the vehicle is lost, for a vehicle whose
    clock runs at `rate` vehicle seconds per wall second.

    A simulator slower than real time (a starved ArduCopter SITL, for one) beats slower
    too: its deadline stretches (at most MAX_STRETCH times); a faster one keeps the wall
    deadline (mavplan's SITL beats in wall time).

    Parameters
    ----------
    gap_s : float
        Wall seconds since the last HEARTBEAT.
    rate : float
        Vehicle seconds per wall second (TimeRate.rate).

    Returns
    -------
    bool
    """
    return gap_s * min(1.0, max(rate, 1.0 / MAX_STRETCH)) > HEARTBEAT_LOST_S


class VehicleLink:
    """Connection to one vehicle; keeps VehicleState current from every message."""

    def __init__(self, url: str, expected_sysid: int, signing: SigningConfig | None = None,
                 tlog: Path | None = None) -> None:
        self.url = url
        self.conn: MavConnection = open_connection(
            url, system_id=expected_sysid, component_id=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER,
            signing=signing)
        with contextlib.suppress(AttributeError, OSError):  # room for telemetry bursts
            self.conn.transport.conn.port.setsockopt(  # type: ignore[attr-defined]
                socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.state = VehicleState()
        self.time_rate = TimeRate()
        self.client = MissionClient(self.conn, target_system=expected_sysid, target_component=1)
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        self.drained = True
        self._handlers: list[Callable[[Any], None]] = []
        self.conn.add_listener(self._on_message)

    @property
    def sysid(self) -> int:
        return self.state.sysid if self.state.sysid is not None else self.conn.system_id

    def on_own_message(self, fn: Callable[[Any], None]) -> None:
        """Call `fn` with every message from the vehicle's own system."""
        self._handlers.append(fn)

    def _on_message(self, msg: Any) -> None:
        if self.tlog is not None:
            self.tlog.write(bytes(msg.get_msgbuf()))
        kind = msg.get_type()
        st = self.state
        if (st.sysid is None and kind == "HEARTBEAT"
                and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
                and int(msg.autopilot) != mavlink.MAV_AUTOPILOT_INVALID):
            self._learn_sysid(int(msg.get_srcSystem()))
        if msg.get_srcSystem() != self.sysid:
            return
        if kind == "HEARTBEAT" and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
            st.last_heartbeat = time.monotonic()
            st.autopilot = int(msg.autopilot)
            st.mav_type = int(msg.type)
            st.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            st.was_armed |= st.armed
            st.custom_mode = int(msg.custom_mode)
            st.system_status = int(msg.system_status)
            self.client.autopilot = st.autopilot
        elif kind == "MISSION_CURRENT":
            st.mission_state = int(getattr(msg, "mission_state", 0))
            st.mission_seq = int(msg.seq)
        elif kind == "SYS_STATUS":
            st.sensors_present = int(msg.onboard_control_sensors_present)
            st.sensors_health = int(msg.onboard_control_sensors_health)
        elif kind == "GPS_RAW_INT":
            st.gps_fix = int(msg.fix_type)
        elif kind == "STATUSTEXT" and int(msg.severity) <= mavlink.MAV_SEVERITY_ERROR:
            st.status_text = str(msg.text).rstrip("\x00")   # e.g. "PreArm: ..."
        elif kind == "GLOBAL_POSITION_INT":
            t = int(msg.time_boot_ms) / 1000.0
            if st.position_time_s is not None and t < st.position_time_s - REBOOT_BACKSTEP_S:
                st.boots += 1
                st.was_armed = st.armed
                self.time_rate = TimeRate()
                log.warning("%s: vehicle %d restarted (boot time %.1f s, was %.1f s)",
                            self.url, self.sysid, t, st.position_time_s)
            st.position_e7 = (int(msg.lat), int(msg.lon))
            st.position_time_s = t
            self.time_rate.add(time.monotonic(), st.position_time_s)
        for fn in self._handlers:
            fn(msg)

    def _learn_sysid(self, sysid: int) -> None:
        self.state.sysid = sysid
        if sysid != self.conn.system_id:
            log.info("%s: vehicle has system id %d; speaking as its companion computer",
                     self.url, sysid)
        # the companion computer of that system: same system id, its own component
        self.conn.system_id = sysid
        self.conn.mav.srcSystem = sysid
        self.client.target_system = sysid

    # ------------------------------------------------------------------ receiving

    def pump(self, timeout: float, batch: int) -> None:
        """Read for up to `timeout`, then what is queued, but at most `batch` messages: a
        vehicle streams telemetry forever."""
        self.conn.recv(timeout)
        self.drained = False
        for _ in range(batch):
            if self.conn.recv(0.0) is None:
                self.drained = True
                break

    def fileno(self) -> int | None:
        """The descriptor to wait on for the vehicle's next datagram (None: unknown)."""
        fd = getattr(getattr(self.conn.transport, "conn", None), "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    @property
    def lost(self) -> bool:
        """No HEARTBEAT for HEARTBEAT_LOST_S of the vehicle's time although everything the
        link held was read."""
        return (self.state.heard and self.drained
                and heartbeat_lost(time.monotonic() - self.state.last_heartbeat,
                                   self.time_rate.rate))

    # ------------------------------------------------------------------ sending

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                     mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                     mavlink.MAV_STATE_ACTIVE)

    def command(self, command: int, *params: float, timeout: float = 5.0) -> int | None:
        """COMMAND_LONG until acknowledged: the MAV_RESULT, or None without an answer."""
        p = list(params) + [0.0] * (7 - len(params))
        deadline = time.monotonic() + timeout
        attempt = 0
        while time.monotonic() < deadline:
            self.conn.mav.command_long_send(self.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                            command, attempt % 256, *p)
            attempt += 1
            ack = self.conn.recv_match(
                lambda m: (m.get_type() == "COMMAND_ACK" and int(m.command) == command
                           and m.get_srcSystem() == self.sysid),
                timeout=min(COMMAND_RETRY_S, max(deadline - time.monotonic(), 0.01)))
            if ack is not None:
                return int(ack.result)
        return None

    def set_message_interval(self, msg_id: int, interval_us: int) -> bool:
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id),
                            float(interval_us), timeout=1.0) == mavlink.MAV_RESULT_ACCEPTED

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # pragma: no cover - closing never matters more than the run
            log.debug("close failed", exc_info=True)
        if self.tlog is not None:
            self.tlog.close()


__all__ = ["HEARTBEAT_LOST_S", "MAX_STRETCH", "REBOOT_BACKSTEP_S", "TlogWriter", "VehicleLink",
           "VehicleState", "heartbeat_lost"]
