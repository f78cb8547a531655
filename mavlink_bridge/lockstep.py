"""TUNNEL payloads of the mission loop: lockstep steps and acks, observation digests.

Lockstep (as PX4's lockstep with its simulator): the SITL advances simulated time only
after every live planning agent has acknowledged the last step. At each step every
vehicle tells its own agent where it is and how many sensor reports the whole fleet has
issued so far; an agent that holds that many distinct reports (its own vehicle's and
those shared by the others) has everything the step produced, replans, uploads, and
acknowledges.

Digests (agent to agent): for each observer, how many of its reports the sender holds
contiguously from sequence 0, and how many in all. A receiver that holds more sends the
missing ones again, so that beliefs converge after a lossy swarm link recovers.

Byte layouts are in docs/protocol.md; all integers little-endian.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

PAYLOAD_TYPE_LOCKSTEP = 32810   # STEP (vehicle -> agent) and ACK (agent -> vehicle)
PAYLOAD_TYPE_DIGEST = 32811     # agent -> agent
VERSION = 1
KIND_STEP = 1
KIND_ACK = 2
KIND_DIGEST = 3
KIND_DIGEST_FINISHED = 4   # same layout: the sender's vehicle is done or lost

STATE_FLYING = 0     # between two cell centres
STATE_AT_CENTRE = 1  # exactly at `cell`'s centre at this step
STATE_DONE = 2       # mission complete (at the goal)
STATE_LOST = 3       # shot down
STATE_GROUND = 4     # not flying a mission yet

_STEP = struct.Struct("<BBIdBhhhhIB")
_ACK = struct.Struct("<BBI")
_ACK_WAKE = struct.Struct("<BBId")
_DIGEST_HEAD = struct.Struct("<BBBB")
_DIGEST_ENTRY = struct.Struct("<BII")
DIGEST_MAX_ENTRIES = (128 - _DIGEST_HEAD.size) // _DIGEST_ENTRY.size


class LockstepDecodeError(ValueError):
    pass


@dataclass(frozen=True)
class Step:
    """One lockstep step as seen by one vehicle."""

    step: int
    time_s: float
    state: int
    cell: tuple[int, int]         # the last cell centre reached
    next_cell: tuple[int, int]    # the centre it flies to, (-1, -1) if none
    total_reports: int            # sensor reports issued by the whole fleet so far
    sysid: int                    # the vehicle's system id


@dataclass(frozen=True)
class Ack:
    step: int
    wake_s: float = math.inf
    """Also stop simulated time once it reaches this (a message due then, on a simulated
    link); inf: only at the next event."""


@dataclass(frozen=True)
class Digest:
    """Per observer: how many reports the sender holds contiguously from seq 0, and how
    many it holds in all (more than the prefix when one went missing for good)."""

    sender: int
    held: tuple[tuple[int, int, int], ...]   # (observer, contiguous prefix, held count)
    finished: bool = False                   # the sender's vehicle is done or lost


def encode_step(s: Step) -> bytes:
    return _STEP.pack(VERSION, KIND_STEP, s.step, s.time_s, s.state, s.cell[0], s.cell[1],
                      s.next_cell[0], s.next_cell[1], s.total_reports, s.sysid)


def encode_ack(a: Ack) -> bytes:
    if math.isfinite(a.wake_s):
        return _ACK_WAKE.pack(VERSION, KIND_ACK, a.step, a.wake_s)
    return _ACK.pack(VERSION, KIND_ACK, a.step)


def encode_digests(d: Digest) -> list[bytes]:
    """One or more payloads (a digest holds at most DIGEST_MAX_ENTRIES observers)."""
    out = []
    entries = list(d.held) or []
    chunks = [entries[i:i + DIGEST_MAX_ENTRIES]
              for i in range(0, len(entries), DIGEST_MAX_ENTRIES)] or [[]]
    for chunk in chunks:
        body = b"".join(_DIGEST_ENTRY.pack(o, n, c) for o, n, c in chunk)
        kind = KIND_DIGEST_FINISHED if d.finished else KIND_DIGEST
        out.append(_DIGEST_HEAD.pack(VERSION, kind, d.sender, len(chunk)) + body)
    return out


def decode(payload: bytes) -> Step | Ack | Digest:
    """Any lockstep/digest payload; LockstepDecodeError if malformed."""
    data = bytes(payload)
    if len(data) < 2 or data[0] != VERSION:
        raise LockstepDecodeError("bad version or empty payload")
    kind = data[1]
    try:
        if kind == KIND_STEP and len(data) == _STEP.size:
            _, _, step, t, state, cx, cy, nx, ny, total, sysid = _STEP.unpack(data)
            return Step(step, t, state, (cx, cy), (nx, ny), total, sysid)
        if kind == KIND_ACK and len(data) == _ACK.size:
            return Ack(_ACK.unpack(data)[2])
        if kind == KIND_ACK and len(data) == _ACK_WAKE.size:
            _, _, step_no, wake = _ACK_WAKE.unpack(data)
            return Ack(step_no, wake if math.isfinite(wake) else math.inf)
        if kind in (KIND_DIGEST, KIND_DIGEST_FINISHED) and len(data) >= _DIGEST_HEAD.size:
            _, _, sender, n = _DIGEST_HEAD.unpack_from(data, 0)
            if len(data) != _DIGEST_HEAD.size + n * _DIGEST_ENTRY.size:
                raise LockstepDecodeError("digest length does not match its entry count")
            held = tuple(_DIGEST_ENTRY.unpack_from(data, _DIGEST_HEAD.size
                                                   + i * _DIGEST_ENTRY.size)
                         for i in range(n))
            return Digest(sender, held, kind == KIND_DIGEST_FINISHED)
    except struct.error as exc:
        raise LockstepDecodeError(str(exc)) from None
    raise LockstepDecodeError(f"unknown kind {kind} or wrong length {len(data)}")


def tunnel_fields(payload: bytes) -> tuple[int, list[int]]:
    """(payload_length, 128-byte payload list) for tunnel_send."""
    if len(payload) > 128:
        raise ValueError("payload exceeds 128 bytes")
    return len(payload), list(payload) + [0] * (128 - len(payload))
