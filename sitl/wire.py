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
import math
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


# --------------------------------------------------------------------------- sending

MAX_DATAGRAM = 1400  # bytes of frames packed into one UDP datagram, as PX4 packs its output


class Outbox:
    """Frames packed into datagrams of at most MAX_DATAGRAM bytes. `urgent` says that
    something waits that should not wait for the next periodic flush."""

    def __init__(self, stats: Any) -> None:
        self.stats = stats  # has tx_messages / tx_datagrams counters
        self.urgent = False
        self._cur: list[bytes] = []
        self._cur_len = 0
        self._dgrams: list[bytes] = []
        self._forced: list[bytes] = []

    def add(self, frame: bytes, messages: int = 1) -> None:
        """One frame (or several MAVLink messages in one bytes) to the current datagram."""
        if self._cur_len + len(frame) > MAX_DATAGRAM and self._cur:
            self._dgrams.append(b"".join(self._cur))
            self._cur, self._cur_len = [], 0
        self._cur.append(frame)
        self._cur_len += len(frame)
        self.stats.tx_messages += messages

    def force(self, frame: bytes) -> None:
        """A frame sent even when the sender is silenced (`take(silent=True)`)."""
        self._forced.append(frame)
        self.urgent = True

    def drop(self) -> None:
        """Forget what waits (the vehicle went silent)."""
        self._cur, self._cur_len, self._dgrams = [], 0, []

    def take(self, silent: bool = False) -> list[bytes]:
        """The datagrams to send now (only the forced ones when `silent`)."""
        self.urgent = False
        if self._cur:
            self._dgrams.append(b"".join(self._cur))
            self._cur, self._cur_len = [], 0
        out, self._dgrams = ([] if silent else self._dgrams), []
        if self._forced:
            out, self._forced = out + self._forced, []
        self.stats.tx_datagrams += len(out)
        return out


def i16(v: float) -> int:
    """An int16 field, saturated."""
    return max(-32768, min(32767, int(v)))


_M = mavlink
_GPI = _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_ATT = _M.MAVLINK_MSG_ID_ATTITUDE
_HDR = struct.Struct("<BBBBBBBHB").pack  # magic, len, flags x2, seq, sys, comp, id (3 bytes)
_GPI_FULL = struct.Struct(
    "<BBBBBBBHB" + _M.MAVLink_global_position_int_message.unpacker.format[1:]).pack
_ATT_FULL = struct.Struct("<BBBBBBBHB" + _M.MAVLink_attitude_message.unpacker.format[1:]).pack
_ATT_16 = struct.Struct("<BBBBBBBHBIfff").pack
_GPI_X = bytes((_M.MAVLink_global_position_int_message.crc_extra,))
_GPI_PACK = _M.MAVLink_global_position_int_message.unpacker.pack
_ATT_X = bytes((_M.MAVLink_attitude_message.crc_extra,))
_ATT_PACK = _M.MAVLink_attitude_message.unpacker.pack


class HotEncoder:
    """GLOBAL_POSITION_INT and ATTITUDE framed inline (same bytes as pymavlink): header and
    payload in one struct call when the payload's last byte is non-zero (no MAVLink 2
    truncation), else the payload is packed, stripped and framed. With a signing key the
    incompat flag is 0x01 and the encoder's signer seals each frame. Shares `enc`'s
    sequence number."""

    def __init__(self, enc: FrameEncoder, heading_rad: float, home_amsl: float) -> None:
        self.enc = enc
        self.cos_h, self.sin_h, self.heading = (math.cos(heading_rad), math.sin(heading_rad),
                                                heading_rad)
        self.home_amsl = home_amsl

    def frames(self, st: Any, g: bool, a: bool, lat: float, lon: float,
               t: float) -> tuple[bytes, int]:
        """(the frames, how many) for navigator state `st` at simulated time t."""
        enc = self.enc
        tb = int(t * 1000 + 0.5) & 0xFFFFFFFF
        out = b""
        seq = enc.seq
        n = 0
        sysid, comp = enc.sysid, enc.compid
        signer = enc.signer
        fl = 0 if signer is None else IFLAG_SIGNED
        if g:
            c, s = self.cos_h, self.sin_h
            vx, vy = st.vx, st.vy
            vn = int((vy * c - vx * s) * 100)
            ve = int((vx * c + vy * s) * 100)
            vd = int(-st.vz * 100)
            if not (-32768 <= vn <= 32767 and -32768 <= ve <= 32767 and -32768 <= vd <= 32767):
                vn, ve, vd = i16(vn), i16(ve), i16(vd)
            hdg = int((st.yaw + self.heading) * 5729.5779513082325) % 36000
            alt = st.alt if -1e6 < st.alt < 1e6 else max(-1e6, min(1e6, st.alt))
            vals = (tb, round(lat * 1e7), round(lon * 1e7),
                    int((self.home_amsl + alt) * 1000), int(alt * 1000), vn, ve, vd, hdg)
            if hdg >= 256:
                fr = _GPI_FULL(0xFD, 28, fl, 0, seq, sysid, comp, _GPI, 0, *vals)
            else:
                pl = _GPI_PACK(*vals).rstrip(b"\x00") or b"\x00"
                fr = _HDR(0xFD, len(pl), fl, 0, seq, sysid, comp, _GPI, 0) + pl
            if signer is None:
                out = fr + _mcrf4xx(_GPI_X, _mcrf4xx(fr[1:], 0xFFFF)).to_bytes(2, "little")
            else:
                out = signer.seal(fr, _GPI_X)
            seq = (seq + 1) & 0xFF
            n = 1
        if a:
            yaw = (st.yaw + self.heading + math.pi) % (2 * math.pi) - math.pi
            yr = st.yaw_rate
            # a float32's top byte is zero only below ~1e-37: then MAVLink 2 truncates
            if abs(yr) > 1e-30:
                fr = _ATT_FULL(0xFD, 28, fl, 0, seq, sysid, comp, _ATT, 0, tb, st.roll, 0.0, yaw,
                               0.0, 0.0, yr)
            elif abs(yaw) > 1e-30:  # straight flight: payload ends with yaw (16 bytes)
                fr = _ATT_16(0xFD, 16, fl, 0, seq, sysid, comp, _ATT, 0, tb, st.roll, 0.0, yaw)
            else:
                pl = _ATT_PACK(tb, st.roll, 0.0, yaw, 0.0, 0.0, 0.0).rstrip(b"\x00") or b"\x00"
                fr = _HDR(0xFD, len(pl), fl, 0, seq, sysid, comp, _ATT, 0) + pl
            if signer is None:
                out += fr + _mcrf4xx(_ATT_X, _mcrf4xx(fr[1:], 0xFFFF)).to_bytes(2, "little")
            else:
                out += signer.seal(fr, _ATT_X)
            seq = (seq + 1) & 0xFF
            n += 1
        enc.seq = seq
        return out, n
