"""MAVLink 2 framing for the simulated vehicles: a fast path for hot telemetry, and PX4's CRC32.

Telemetry dominates what a SITL fleet sends (PX4's onboard link streams GLOBAL_POSITION_INT
at 50 Hz and ATTITUDE at 100 Hz, MAVLINK.md section 4.3), and pymavlink's generic
`msg.pack()` costs ~10 us per message. `FrameEncoder.pack_values` builds the frame from the
dialect's own `struct` format and CRC_EXTRA with fastcrc (pymavlink's own dependency), about
4x cheaper, byte-identical to pymavlink's output (tests check this). Rare messages go through
pymavlink (`pack_msg`) with the same sequence counter.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable
from typing import Any

import fastcrc

from mavlink_bridge.dialect import mavlink

_mcrf4xx = fastcrc.crc16.mcrf4xx
_HEADER = struct.Struct("<BBBBBBHB")  # len, incompat, compat, seq, sys, comp, id lo16, id hi8
_EXTRA = [bytes((i,)) for i in range(256)]


class FrameEncoder:
    """Encodes MAVLink 2 frames from one (sysid, compid), with one running sequence number."""

    def __init__(self, sysid: int, compid: int = 1) -> None:
        self.sysid = sysid
        self.compid = compid
        self.seq = 0
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._mav.robust_parsing = True

    def frame(self, msgid: int, crc_extra: int, payload: bytes) -> bytes:
        """Header + payload (trailing zeros stripped, as MAVLink 2 requires) + CRC."""
        payload = payload.rstrip(b"\x00") or b"\x00"
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        body = _HEADER.pack(len(payload), 0, 0, seq, self.sysid, self.compid,
                            msgid & 0xFFFF, msgid >> 16) + payload
        crc = _mcrf4xx(_EXTRA[crc_extra], _mcrf4xx(body, 0xFFFF))
        return b"\xfd" + body + crc.to_bytes(2, "little")

    def pack_values(self, cls: Any, *values: Any) -> bytes:
        """Values in the class's wire order (`cls.ordered_fieldnames`, arrays flattened)."""
        return self.frame(cls.id, cls.crc_extra, cls.unpacker.pack(*values))

    def pack_msg(self, msg: Any) -> bytes:
        """Any pymavlink message object, through pymavlink, sharing this encoder's seq."""
        self._mav.seq = self.seq
        data: bytes = msg.pack(self._mav)  # pack() uses mav.seq; MAVLink.send() would bump it
        self.seq = (self.seq + 1) & 0xFF
        return bytes(data)


# --------------------------------------------------------------------------- PX4 CRC32

_CRC_ITEM = struct.Struct("<BHB4f")


def crc32part(data: bytes, crc: int) -> int:
    """NuttX/PX4 `crc32part`: the reflected 0xEDB88320 table CRC with no pre/post inversion.

    zlib.crc32 inverts before and after, so invert around it to get the raw update."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def item_crc_bytes(frame: int, command: int, autocontinue: int, params: tuple[float, ...],
                   x: int, y: int, z: float) -> bytes:
    """PX4's packed CrcMissionItem_t {u8 frame; u16 command; u8 autocontinue; float params[7]}.

    In INT mode PX4 reads MISSION_ITEM_INT through a mavlink_mission_item_t, so params[4..5]
    carry the raw int32 bits of x and y (MAVLINK.md section 1.5; mavlink_mission.cpp)."""
    head = _CRC_ITEM.pack(frame & 0xFF, command & 0xFFFF, autocontinue & 0xFF, *params)
    return head + struct.pack("<iif", x, y, z)


def plan_crc32(items: Iterable[Any]) -> int:
    """Running CRC32 over the items of one plan, starting from 0, as PX4 computes the
    opaque_id / mission_id / fence_id / rally_points_id. `items` are MissionItem-like."""
    crc = 0
    for it in items:
        crc = crc32part(item_crc_bytes(it.frame, it.command, it.autocontinue,
                                       (it.param1, it.param2, it.param3, it.param4),
                                       it.x, it.y, it.z), crc)
    return crc
