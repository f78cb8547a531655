"""A few PX4 parameters over the MAVLink parameter protocol.

QGroundControl downloads every parameter on connect and will not go on without an answer,
and MAVSDK's Action.get/set_takeoff_altitude read and write MIS_TAKEOFF_ALT. This serves
the handful of PX4 parameters the simulated vehicle actually uses, with PX4's names, types
and defaults (docs/missions.md#mission-items, docs/sitl.md#ports-and-ids); INT32 values are
carried bytewise in PARAM_VALUE's
float, as PX4 does (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).

With `c_cast` it answers as ArduPilot's GCS_Param does: integer values cast to the float
(INT8 / INT16 / INT32 types as declared), a read by name or a set answered with
param_index -1 (65535 on the wire), and an unknown name or a NaN / inf set not answered.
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
INT16 = M.MAV_PARAM_TYPE_INT16
INT8 = M.MAV_PARAM_TYPE_INT8
INTEGER_TYPES = frozenset({INT8, INT16, INT32})
NO_INDEX = 65535  # PARAM_VALUE.param_index -1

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
                 on_change: Callable[[str, float], None] | None = None,
                 c_cast: bool = False) -> None:
        self.sysid = sysid
        self.c_cast = c_cast
        self.compid = compid
        self.params = params
        self.index = {p.name: k for k, p in enumerate(params)}
        self._send = send
        self._on_change = on_change
        self.rejected = 0

    def value(self, name: str) -> float:
        return self.params[self.index[name]].value

    def _value_msg(self, k: int, index: int | None = None) -> Any:
        p = self.params[k]
        raw = float(p.value) if self.c_cast else encode_value(p)
        return M.MAVLink_param_value_message(p.name.encode(), raw, p.ptype,
                                             len(self.params), k if index is None else index)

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
                # ArduPilot echoes the index asked: -1 for a read by name
                by_name = self.c_cast and msg.param_index < 0
                self._send(self._value_msg(k, NO_INDEX if by_name else None))
            else:
                self.rejected += 1
            return True
        k = self.index.get(name, -1)
        if k < 0:
            self.rejected += 1  # PX4 ignores unknown names (the GCS times out and retries)
            return True
        p = self.params[k]
        raw = float(msg.param_value)
        v = raw if self.c_cast else decode_value(p.ptype, raw)
        if self.c_cast and not math.isfinite(v):
            self.rejected += 1  # ArduPilot drops it without an answer
            return True
        if math.isfinite(v) and p.lo <= v <= p.hi:
            p.value = float(int(v)) if p.ptype in INTEGER_TYPES else v
            if self._on_change is not None:
                self._on_change(p.name, p.value)
        else:
            self.rejected += 1
        # the value now in force, as PX4 answers; ArduPilot without an index
        self._send(self._value_msg(k, NO_INDEX if self.c_cast else None))
        return True


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
