"""MAVLink 2 framing for the simulated vehicles: a fast path for hot telemetry, and PX4's CRC32.

Telemetry dominates what a SITL fleet sends (PX4's onboard link streams GLOBAL_POSITION_INT
at 50 Hz and ATTITUDE at 100 Hz, docs/sitl.md#what-a-vehicle-speaks), and pymavlink's generic
`msg.pack()` costs ~10 us per message. `FrameEncoder.pack_values` builds the frame from the
dialect's own `struct` format and CRC_EXTRA with fastcrc (pymavlink's own dependency), about
4x cheaper, byte-identical to pymavlink's output (tests check this). Rare messages go through
pymavlink (`pack_msg`) with the same sequence counter.

With a signing key (docs/protocol.md#4-signing) every frame leaves signed: incompat flag 0x01,
the CRC over that header, then link id, a 48-bit timestamp (10 us units since 2015-01-01,
strictly increasing per encoder, never behind the wall clock) and the first 6 bytes of
sha256(key + frame). `SigningParser` is the receiving half: pymavlink's parser with a
signature check that never moves a stream's timestamp for a badly signed packet (the
pymavlink flaw, docs/protocol.md#4-signing) and that counts what it rejects.
"""

from __future__ import annotations

import hashlib
import struct
import time
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import fastcrc

from mavlink_bridge.dialect import mavlink

_mcrf4xx = fastcrc.crc16.mcrf4xx
_HEADER = struct.Struct("<BBBBBBHB")  # len, incompat, compat, seq, sys, comp, id lo16, id hi8
_EXTRA = [bytes((i,)) for i in range(256)]
SIGNING_EPOCH_UNIX = 1420070400  # 2015-01-01 00:00 GMT
IFLAG_SIGNED = 0x01
NEW_STREAM_MAX_AGE = 6_000_000  # 1 minute in 10 us units
_TS48 = struct.Struct("<IH")


def signing_timestamp_now() -> int:
    """The wall clock in signing units: 10 us since 2015-01-01 (docs/protocol.md#4-signing)."""
    return int((time.time() - SIGNING_EPOCH_UNIX) * 100_000)


class FrameSigner:
    """Signs finished frames from one sender: one key, one link id, one timestamp stream."""

    def __init__(self, key: bytes, link_id: int = 0) -> None:
        if len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        if not 0 <= link_id <= 255:
            raise ValueError("link_id must be 0..255")
        self._h0 = hashlib.sha256(key)
        self.link_id = link_id
        self._link = bytes((link_id,))
        self.timestamp = 0

    def __repr__(self) -> str:  # keep the key out of logs
        return f"FrameSigner(link_id={self.link_id}, timestamp={self.timestamp})"

    def next_timestamp(self) -> int:
        """Strictly increasing, and following the wall clock (receivers reject a new
        stream more than a minute behind theirs)."""
        now = signing_timestamp_now()
        ts = self.timestamp + 1
        if now > ts:
            ts = now
        self.timestamp = ts
        return ts

    def seal(self, body: bytes, crc_extra: bytes) -> bytes:
        """`body` = magic + header (incompat flags already 0x01) + payload, no CRC:
        returns the complete signed frame."""
        crc = _mcrf4xx(crc_extra, _mcrf4xx(body[1:], 0xFFFF))
        ts = self.next_timestamp()
        head = body + crc.to_bytes(2, "little") + self._link + _TS48.pack(
            ts & 0xFFFFFFFF, ts >> 32)
        h = self._h0.copy()
        h.update(head)
        return head + h.digest()[:6]


class FrameEncoder:
    """Encodes MAVLink 2 frames from one (sysid, compid), with one running sequence number."""

    def __init__(self, sysid: int, compid: int = 1, signer: FrameSigner | None = None) -> None:
        self.sysid = sysid
        self.compid = compid
        self.seq = 0
        self.signer = signer
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._mav.robust_parsing = True

    def frame(self, msgid: int, crc_extra: int, payload: bytes) -> bytes:
        """Header + payload (trailing zeros stripped, as MAVLink 2 requires) + CRC
        (+ the signature block when signing)."""
        payload = payload.rstrip(b"\x00") or b"\x00"
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        signer = self.signer
        body = _HEADER.pack(len(payload), 0 if signer is None else IFLAG_SIGNED, 0, seq,
                            self.sysid, self.compid, msgid & 0xFFFF, msgid >> 16) + payload
        if signer is not None:
            return signer.seal(b"\xfd" + body, _EXTRA[crc_extra])
        crc = _mcrf4xx(_EXTRA[crc_extra], _mcrf4xx(body, 0xFFFF))
        return b"\xfd" + body + crc.to_bytes(2, "little")

    def pack_values(self, cls: Any, *values: Any) -> bytes:
        """Values in the class's wire order (`cls.ordered_fieldnames`, arrays flattened)."""
        return self.frame(cls.id, cls.crc_extra, cls.unpacker.pack(*values))

    def pack_msg(self, msg: Any) -> bytes:
        """Any pymavlink message object, through pymavlink, sharing this encoder's seq."""
        if self.signer is not None:  # pymavlink packs the payload; we frame and sign it
            raw: bytes = msg.pack(self._mav)
            return self.frame(raw[7] | raw[8] << 8 | raw[9] << 16, msg.crc_extra,
                              bytes(raw[10:10 + raw[1]]))
        self._mav.seq = self.seq
        data: bytes = msg.pack(self._mav)  # pack() uses mav.seq; MAVLink.send() would bump it
        self.seq = (self.seq + 1) & 0xFF
        return bytes(data)


# --------------------------------------------------------------------------- receiving

@dataclass
class SigningCounts:
    """What the signature check of one vehicle accepted and rejected
    (docs/protocol.md#4-signing)."""

    accepted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0  # timestamp not newer than its stream's, or a new stream > 1 min old

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed


class SignatureChecker:
    """The receiver's rules of docs/protocol.md#4-signing, in the right order: the hash first, so a
    badly signed packet never touches the stream timestamps (unlike pymavlink's
    check_signature, docs/protocol.md#4-signing), then the per-(link id, sysid, compid) timestamp.

    Kept apart from the parser so that its state survives a parser reset."""

    def __init__(self, key: bytes, counts: SigningCounts | None = None) -> None:
        if len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        self.key = key
        self._h0 = hashlib.sha256(key)
        self.counts = counts if counts is not None else SigningCounts()
        self.streams: dict[tuple[int, int, int], int] = {}
        self.local_ts = 0

    def __repr__(self) -> str:  # keep the key out of logs
        return f"SignatureChecker(streams={len(self.streams)}, counts={self.counts})"

    def check(self, msgbuf: bytes | bytearray, sysid: int, compid: int) -> bool:
        """`msgbuf` is one whole signed frame (CRC already checked by the parser)."""
        h = self._h0.copy()
        h.update(msgbuf[:-6])
        if h.digest()[:6] != msgbuf[-6:]:
            self.counts.bad_signature += 1
            return False
        lo, hi = _TS48.unpack_from(msgbuf, len(msgbuf) - 12)
        ts = lo + (hi << 32)
        stream = (msgbuf[-13], sysid, compid)
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                self.counts.replayed += 1
                return False
        else:
            local = max(self.local_ts, signing_timestamp_now())
            if ts + NEW_STREAM_MAX_AGE < local:
                self.counts.replayed += 1
                return False
        self.streams[stream] = ts
        if ts > self.local_ts:
            self.local_ts = ts
        self.counts.accepted += 1
        return True

    def signing_rejection(self, bad: Any) -> bool:
        """For a BAD_DATA message from a `SigningParser`: True if it is a signing
        rejection, counted here as unsigned when the frame carried no signature (signed
        ones were counted by `check`)."""
        if getattr(bad, "reason", "") != "Invalid signature":
            return False
        data = bad.data
        if not (len(data) > 2 and data[0] == 0xFD and data[2] & IFLAG_SIGNED):
            self.counts.unsigned += 1
        return True


_MAVLinkBase: Any = mavlink.MAVLink


class SigningParser(_MAVLinkBase):
    """pymavlink's robust parser, rejecting unsigned frames and checking signatures with a
    `SignatureChecker`. A rejected frame comes out as BAD_DATA "Invalid signature"; the
    checker has counted signed ones, `SignatureChecker.signing_rejection` the rest."""

    def __init__(self, checker: SignatureChecker) -> None:
        super().__init__(None, 0, 0)
        self.robust_parsing = True
        self.checker = checker
        self.signing.secret_key = checker.key  # makes decode() demand a signature
        self.signing.allow_unsigned_callback = None

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        return self.checker.check(msgbuf, srcSystem, srcComponent)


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
    carry the raw int32 bits of x and y (docs/protocol.md#px4-vehicle-side; PX4's
    mavlink_mission.cpp)."""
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
