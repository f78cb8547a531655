"""The commands every simulated vehicle answers, in a table keyed by the dialect's names.

A personality (sitl/personality.py, sitl/ardupilot.py) adds to or replaces entries of
COMMANDS; `dispatch` answers a COMMAND_LONG / COMMAND_INT addressed to the vehicle with a
COMMAND_ACK (unknown commands UNSUPPORTED) and then sends what the handler asked for
(docs/sitl.md#what-a-vehicle-speaks).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from mavlink_bridge.dialect import mavlink
from sitl.navigator import MAIN_AUTO, SUB_LOITER, SUB_MISSION
from sitl.personality import (
    R_ACCEPTED,
    R_DENIED,
    R_UNSUPPORTED,
    Handler,
    as_int,
    land_command,
    rtl_command,
)

if TYPE_CHECKING:
    from sitl.vehicle import Vehicle

__all__ = ["COMMANDS", "dispatch"]

M = mavlink
MAX_SPEED_MPS = 300.0  # DO_CHANGE_SPEED beyond this is refused


def command_params(msg: Any) -> list[float]:
    """param1..7 of a COMMAND_LONG, or of a COMMAND_INT with x / y back in degrees."""
    p = [msg.param1, msg.param2, msg.param3, msg.param4]
    if msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_LONG:
        return p + [msg.param5, msg.param6, msg.param7]
    return p + [msg.x / 1e7, msg.y / 1e7, msg.z]


def dispatch(v: Vehicle, table: dict[int, Handler], msg: Any) -> None:
    """Answer one COMMAND_LONG / COMMAND_INT with the handler of `table` for it."""
    if msg.target_system not in (v.sysid, 0) or msg.target_component not in (v.compid, 0):
        v.stats.rx_not_for_us += 1
        return
    v.stats.commands += 1
    cmd = int(msg.command)
    handler = table.get(cmd)
    followups: list[Any] = []
    if handler is None:
        result = R_UNSUPPORTED
        v.stats.commands_unsupported += 1
    else:
        result = handler(v, command_params(msg), followups)
    v.send_msg(M.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                             msg.get_srcComponent()))
    for f in followups:
        if callable(f):
            f()  # frames built at send time (telemetry asked for by REQUEST_MESSAGE)
        else:
            v.send_msg(f)


def _request_message(v: Vehicle, p: list[float], out: list[Any]) -> int:
    mid = as_int(p[0], 0, 0xFFFFFF)
    if mid is None:
        return R_DENIED
    m = v.streams.message_for(mid)
    if m is None:
        return R_UNSUPPORTED
    out.append(m)
    return R_ACCEPTED


def _autopilot_caps(v: Vehicle, p: list[float], out: list[Any]) -> int:
    out.append(v.ap.autopilot_version())
    return R_ACCEPTED


def _set_interval(v: Vehicle, p: list[float], out: list[Any]) -> int:
    mid = as_int(p[0], 0, 0xFFFF)
    if mid is None or not math.isfinite(p[1]):
        return R_DENIED
    return v.streams.set_interval(mid, p[1])


def _get_interval(v: Vehicle, p: list[float], out: list[Any]) -> int:
    mid = as_int(p[0], 0, 0xFFFF)
    if mid is None:
        return R_DENIED
    out.append(M.MAVLink_message_interval_message(mid, v.streams.interval_us(mid)))
    return R_ACCEPTED


def _change_speed(v: Vehicle, p: list[float], out: list[Any]) -> int:
    if p[1] == -2:
        v.nav.speed = v.nav.cruise
    elif math.isfinite(p[1]) and 0 < p[1] <= MAX_SPEED_MPS:
        v.nav.speed = float(p[1])
    elif p[1] != -1:
        return R_DENIED
    return R_ACCEPTED


def _pause_continue(v: Vehicle, p: list[float], out: list[Any]) -> int:
    if p[0] == 0:
        v.nav.set_mode(MAIN_AUTO, SUB_LOITER)
        return R_ACCEPTED
    return R_ACCEPTED if v.nav.set_mode(MAIN_AUTO, SUB_MISSION) else R_DENIED


def _reposition(v: Vehicle, p: list[float], out: list[Any]) -> int:
    lat, lon, alt = p[4], p[5], p[6]
    if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90
            and abs(lon) <= 180) or not v.nav.armed:
        return R_DENIED
    if math.isfinite(alt) and not -1000 <= alt <= 20000:
        return R_DENIED
    u, w = v.georef.latlon_to_grid(lat, lon)
    s = v.scenario.grid.cell_size_m
    z = alt - v.opts.home_amsl if math.isfinite(alt) else v.nav.st.alt
    v.nav.hold_at(float(u) * s, float(w) * s, z)
    return R_ACCEPTED


COMMANDS: dict[int, Handler] = {
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _autopilot_caps,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: _get_interval,
    M.MAV_CMD_NAV_LAND: land_command,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: rtl_command,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_DO_PAUSE_CONTINUE: _pause_continue,
    M.MAV_CMD_DO_REPOSITION: _reposition,
}
