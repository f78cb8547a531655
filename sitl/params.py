"""A few PX4 parameters over the MAVLink parameter protocol.

QGroundControl downloads every parameter on connect and will not go on without an answer,
and MAVSDK's Action.get/set_takeoff_altitude read and write MIS_TAKEOFF_ALT. This serves
the handful of PX4 parameters the simulated vehicle actually uses, with PX4's names, types
and defaults (docs/missions.md#mission-items, docs/sitl.md#ports-and-ids); INT32 values are
carried bytewise in PARAM_VALUE's
float, as PX4 does (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavlink_bridge.dialect import mavlink as M

REAL32 = M.MAV_PARAM_TYPE_REAL32
INT32 = M.MAV_PARAM_TYPE_INT32

GF_ACTIONS = {"none": 0, "hold": 2, "rtl": 3, "land": 5}  # PX4 GF_ACTION values


@dataclass
class Param:
    name: str
    ptype: int
    value: float
    lo: float
    hi: float


def encode_value(p: Param) -> float:
    if p.ptype == INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(p.value)))[0])
    return float(p.value)


def decode_value(ptype: int, raw: float) -> float:
    if ptype == INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


class ParamServer:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET for one vehicle."""

    def __init__(self, sysid: int, compid: int, params: list[Param],
                 send: Callable[[Any], None],
                 on_change: Callable[[str, float], None] | None = None) -> None:
        self.sysid = sysid
        self.compid = compid
        self.params = params
        self.index = {p.name: k for k, p in enumerate(params)}
        self._send = send
        self._on_change = on_change
        self.rejected = 0

    def value(self, name: str) -> float:
        return self.params[self.index[name]].value

    def _value_msg(self, k: int) -> Any:
        p = self.params[k]
        return M.MAVLink_param_value_message(p.name.encode(), encode_value(p), p.ptype,
                                             len(self.params), k)

    def handle(self, msg: Any) -> bool:
        """True if `msg` was a parameter message (addressed to us or not)."""
        mid = msg.get_msgId()
        if mid not in (M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
                       M.MAVLINK_MSG_ID_PARAM_SET):
            return False
        if msg.target_system != self.sysid or msg.target_component not in (self.compid, 0):
            return True
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            for k in range(len(self.params)):
                self._send(self._value_msg(k))
            return True
        name = _name(msg.param_id)
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            k = self.index.get(name, -1) if msg.param_index < 0 else int(msg.param_index)
            if 0 <= k < len(self.params):
                self._send(self._value_msg(k))
            else:
                self.rejected += 1
            return True
        k = self.index.get(name, -1)
        if k < 0:
            self.rejected += 1  # PX4 ignores unknown names (the GCS times out and retries)
            return True
        p = self.params[k]
        v = decode_value(p.ptype, float(msg.param_value))
        if math.isfinite(v) and p.lo <= v <= p.hi:
            p.value = float(int(v)) if p.ptype == INT32 else v
            if self._on_change is not None:
                self._on_change(p.name, p.value)
        else:
            self.rejected += 1
        self._send(self._value_msg(k))  # the value now in force, as PX4 answers
        return True


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
