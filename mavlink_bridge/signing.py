"""MAVLink 2 message signing (docs/protocol.md#4-signing): key files, setup, rejection counting.

Why here and not just pymavlink: pymavlink's check_signature() records a packet's
timestamp *before* checking its signature, so one forged packet with a future timestamp
locks the genuine sender out (docs/protocol.md#4-signing). `SignatureGuard`
snapshots the stream timestamps before each packet and restores them when the packet is
rejected, and classifies rejections (unsigned / bad signature / replayed) for counting.

Key file format: the 32-byte secret either as exactly 32 raw bytes, or as 64 hexadecimal
characters (surrounding whitespace, e.g. a trailing newline, is ignored).
"""

from __future__ import annotations

import hashlib
import os
import string
import struct
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mission_planner.errors import InputError

KEY_LEN = 32
SIGNING_EPOCH_UNIX = 1420070400  # 2015-01-01 00:00 GMT
IFLAG_SIGNED = 0x01
SIGNATURE_BLOCK_LEN = 13


class SigningKeyError(InputError):
    """A key file that does not hold a 32-byte secret."""


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The 32-byte secret in `path` (raw 32 bytes, or 64 hex characters)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot read signing key: {exc.strerror or exc}") from exc
    return parse_key(data, str(p))


def parse_key(data: bytes, source: str = "key") -> bytes:
    stripped = data.strip()
    if len(stripped) == 2 * KEY_LEN and all(chr(c) in string.hexdigits for c in stripped):
        return bytes.fromhex(stripped.decode("ascii"))
    if len(data) == KEY_LEN:
        return bytes(data)
    raise SigningKeyError(
        f"{source}: signing key must be {KEY_LEN} raw bytes or {2 * KEY_LEN} hex characters "
        f"(file has {len(data)} bytes)")


def write_key(path: str | os.PathLike[str], key: bytes | None = None) -> bytes:
    """Write a (new random) key as 64 hex characters, mode 0600, atomically."""
    key = os.urandom(KEY_LEN) if key is None else key
    if len(key) != KEY_LEN:
        raise ValueError(f"key must be {KEY_LEN} bytes")
    p = Path(path)
    fd, tmp = tempfile.mkstemp(dir=p.parent or ".", prefix=f".{p.name}.")
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    os.chmod(tmp, 0o600)
    os.replace(tmp, p)
    return key


def timestamp_now() -> int:
    """Signing timestamp: 10 us units since 2015-01-01 (docs/protocol.md#4-signing)."""
    return int((time.time() - SIGNING_EPOCH_UNIX) * 100_000)


@dataclass(frozen=True)
class SigningConfig:
    """How one connection signs and checks."""

    key: bytes
    link_id: int = 0
    sign_outgoing: bool = True
    allow_unsigned: Callable[[int], bool] | None = None
    """msg_id -> accept it unsigned (e.g. RADIO_STATUS); None = accept nothing unsigned.
    Like pymavlink's callback it is only asked about *unsigned* packets here: a badly
    signed packet is always rejected."""

    def __post_init__(self) -> None:
        if len(self.key) != KEY_LEN:
            raise ValueError(f"signing key must be {KEY_LEN} bytes")
        if not 0 <= self.link_id <= 255:
            raise ValueError("link_id must be 0..255")


@dataclass
class SigningStats:
    accepted_signed: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed


def apply_signing(mav: Any, config: SigningConfig) -> None:
    """Configure a pymavlink MAVLink object to sign with config.key."""
    s = mav.signing
    s.secret_key = config.key
    s.link_id = config.link_id
    s.timestamp = max(int(s.timestamp or 0), timestamp_now())
    s.sign_outgoing = config.sign_outgoing
    allow = config.allow_unsigned

    def allow_unsigned_callback(_mav: Any, msg_id: int) -> bool:
        return bool(allow(msg_id)) if allow is not None else False

    s.allow_unsigned_callback = allow_unsigned_callback if allow is not None else None


_SIGN_TS = struct.Struct("<IH")


class SignatureGuard:
    """Wraps parsing of one packet: restores timestamps on rejection and classifies it."""

    def __init__(self, mav: Any) -> None:
        self.mav = mav
        self.stats = SigningStats()
        self._snapshot: dict[tuple[int, int, int], int] = {}
        self._local_ts = 0

    @property
    def active(self) -> bool:
        return self.mav.signing.secret_key is not None

    def before(self) -> None:
        s = self.mav.signing
        self._snapshot = dict(s.stream_timestamps)
        self._local_ts = s.timestamp

    def rejected(self, frame: bytes) -> str:
        """Called for a frame pymavlink rejected as "Invalid signature"; returns the kind."""
        s = self.mav.signing
        s.stream_timestamps.clear()
        s.stream_timestamps.update(self._snapshot)
        s.timestamp = self._local_ts
        kind = classify_rejection(frame, self._snapshot, self._local_ts)
        if kind == "unsigned":
            self.stats.unsigned += 1
        elif kind == "replayed":
            self.stats.replayed += 1
        else:
            self.stats.bad_signature += 1
        return kind

    def accepted(self, msg: Any) -> None:
        if getattr(msg, "_signed", False):
            self.stats.accepted_signed += 1

    def quick_reject(self, datagram: bytes) -> str | None:
        """'unsigned' or 'bad_signature' for a datagram that is exactly one MAVLink 2 frame
        that signing refuses, told from its header and a SHA-256 alone; None: parse it.

        Why: pymavlink computes the frame's CRC in Python before it looks at the signature
        (about 0.25 ms a frame), so a flood of forged packets would otherwise hold up the
        good ones behind it. Replays (a valid signature, an old timestamp) still go the
        parser's way.
        """
        s = self.mav.signing
        if s.secret_key is None or len(datagram) < 12 or datagram[0] != 0xFD:
            return None
        signed = datagram[2] & IFLAG_SIGNED
        if len(datagram) != 12 + datagram[1] + (SIGNATURE_BLOCK_LEN if signed else 0):
            return None
        if not signed:
            msg_id = datagram[7] | datagram[8] << 8 | datagram[9] << 16
            allow = s.allow_unsigned_callback
            if allow is not None and allow(self.mav, msg_id):
                return None
            self.stats.unsigned += 1
            return "unsigned"
        if hashlib.sha256(bytes(s.secret_key) + datagram[:-6]).digest()[:6] != datagram[-6:]:
            self.stats.bad_signature += 1
            return "bad_signature"
        return None


def classify_rejection(frame: bytes, streams: dict[tuple[int, int, int], int],
                       local_ts: int) -> str:
    """'unsigned', 'replayed' (timestamp not newer than the stream's, or a new stream more
    than a minute old) or 'bad_signature'."""
    if len(frame) < 10 or frame[0] != 0xFD or not frame[2] & IFLAG_SIGNED:
        return "unsigned"
    if len(frame) < 10 + 2 + SIGNATURE_BLOCK_LEN:
        return "bad_signature"
    link_id = frame[-13]
    lo, hi = _SIGN_TS.unpack(frame[-12:-6])
    ts = lo + (hi << 32)
    key = (link_id, frame[5], frame[6])
    if key in streams:
        if ts <= streams[key]:
            return "replayed"
    elif ts + 6_000_000 < local_ts:
        return "replayed"
    return "bad_signature"
