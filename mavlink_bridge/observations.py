"""Observation payloads carried in standard TUNNEL (385) messages.

Why TUNNEL: it is a common.xml message, so every MAVLink stack parses, routes and signs
it, while a private message id would be dropped by PX4/QGC/MAVSDK as a bad CRC
(docs/protocol.md#1-dialect). payload_type comes from the 32768-65535 local-experiment range.

The payload layout (version 1, little endian) is documented byte by byte in
docs/protocol.md:

    off size field
    0   1    version        (1)
    1   1    kind           (1 sensor report, 2 shared/relayed observation)
    2   1    observer       system id of the UAV that sensed the cells (1..255)
    3   1    count          number of cells n (1..MAX_CELLS)
    4   4    seq            per-observer sequence number, u32
    8   4    time_ms        observer's mission time in ms, u32
    12  4n   cells          n x (x u16, y u16)
    12+4n ceil(n/8) states  bit i (LSB first) = state of cell i, 1 = occupied; pad bits 0

Decoding is strict: anything that is not exactly this shape raises
ObservationDecodeError, and ObservationReceiver turns that into a counter (it never
raises out of a receive loop).
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

log = logging.getLogger(__name__)

PAYLOAD_TYPE_OBSERVATION = 32800
"""TUNNEL.payload_type of observation payloads (local range, docs/protocol.md#1-dialect)."""
PAYLOAD_TYPE_RESERVED = 32801
"""Reserved for acknowledgements/digests of observations (not used yet)."""

VERSION = 1
KIND_REPORT = 1
"""A UAV's own sensor reading."""
KIND_SHARED = 2
"""An observation relayed by a UAV other than the observer."""
KINDS = (KIND_REPORT, KIND_SHARED)

TUNNEL_PAYLOAD_MAX = 128
HEADER = struct.Struct("<BBBBII")
HEADER_SIZE = HEADER.size  # 12
CELL = struct.Struct("<HH")


def _payload_size(n: int) -> int:
    return HEADER_SIZE + CELL.size * n + (n + 7) // 8


MAX_CELLS = max(n for n in range(1, 64) if _payload_size(n) <= TUNNEL_PAYLOAD_MAX)
"""Most cells one TUNNEL can carry (28)."""

U32 = 0xFFFFFFFF

ObservedCell = tuple[tuple[int, int], bool]


class ObservationDecodeError(ValueError):
    """A payload that is not a well-formed observation."""


@dataclass(frozen=True)
class Observation:
    """Cells one UAV sensed, with their states (True = occupied by a hostile agent)."""

    observer: int
    seq: int
    time_ms: int
    cells: tuple[ObservedCell, ...]
    kind: int = KIND_REPORT


def encode_observation(obs: Observation) -> bytes:
    """Payload bytes for one TUNNEL; ValueError if a field is out of range or it won't fit."""
    n = len(obs.cells)
    if not 1 <= n <= MAX_CELLS:
        raise ValueError(f"observation has {n} cells; one payload holds 1..{MAX_CELLS}")
    if obs.kind not in KINDS:
        raise ValueError(f"unknown observation kind {obs.kind}")
    if not 1 <= obs.observer <= 255:
        raise ValueError(f"observer system id {obs.observer} not in 1..255")
    if not 0 <= obs.seq <= U32:
        raise ValueError(f"seq {obs.seq} does not fit u32")
    if not 0 <= obs.time_ms <= U32:
        raise ValueError(f"time_ms {obs.time_ms} does not fit u32")
    out = bytearray(HEADER.pack(VERSION, obs.kind, obs.observer, n, obs.seq, obs.time_ms))
    bits = bytearray((n + 7) // 8)
    seen: set[tuple[int, int]] = set()
    for i, ((x, y), state) in enumerate(obs.cells):
        if not (0 <= x <= 0xFFFF and 0 <= y <= 0xFFFF):
            raise ValueError(f"cell {(x, y)} does not fit u16")
        if (x, y) in seen:
            raise ValueError(f"cell {(x, y)} appears twice")
        seen.add((x, y))
        out += CELL.pack(x, y)
        if state:
            bits[i // 8] |= 1 << (i % 8)
    out += bits
    assert len(out) == _payload_size(n) <= TUNNEL_PAYLOAD_MAX
    return bytes(out)


def decode_observation(payload: bytes) -> Observation:
    """Inverse of encode_observation; ObservationDecodeError on anything malformed."""
    data = bytes(payload)
    if len(data) < HEADER_SIZE:
        raise ObservationDecodeError(f"payload of {len(data)} bytes is shorter than the header")
    version, kind, observer, n, seq, time_ms = HEADER.unpack_from(data, 0)
    if version != VERSION:
        raise ObservationDecodeError(f"unsupported payload version {version}")
    if kind not in KINDS:
        raise ObservationDecodeError(f"unknown observation kind {kind}")
    if observer == 0:
        raise ObservationDecodeError("observer system id 0")
    if not 1 <= n <= MAX_CELLS:
        raise ObservationDecodeError(f"cell count {n} not in 1..{MAX_CELLS}")
    if len(data) != _payload_size(n):
        raise ObservationDecodeError(
            f"payload of {len(data)} bytes, {_payload_size(n)} expected for {n} cells")
    bits_off = HEADER_SIZE + CELL.size * n
    bits = data[bits_off:]
    if n % 8 and bits[-1] >> (n % 8):
        raise ObservationDecodeError("non-zero padding bits in the state bitmap")
    cells: list[ObservedCell] = []
    seen: set[tuple[int, int]] = set()
    for i in range(n):
        x, y = CELL.unpack_from(data, HEADER_SIZE + CELL.size * i)
        if (x, y) in seen:
            raise ObservationDecodeError(f"cell {(x, y)} appears twice")
        seen.add((x, y))
        cells.append(((x, y), bool(bits[i // 8] >> (i % 8) & 1)))
    return Observation(observer=observer, seq=seq, time_ms=time_ms, cells=tuple(cells),
                       kind=kind)


def split_cells(observer: int, first_seq: int, time_ms: int, cells: Sequence[ObservedCell],
                kind: int = KIND_REPORT) -> list[Observation]:
    """Chunks of at most MAX_CELLS cells with consecutive sequence numbers (wrapping u32)."""
    return [Observation(observer, (first_seq + k) & U32, time_ms,
                        tuple(cells[i:i + MAX_CELLS]), kind)
            for k, i in enumerate(range(0, len(cells), MAX_CELLS))]


def tunnel_payload(payload: bytes) -> list[int]:
    """The 128-element TUNNEL.payload array for `payload` (zero padded)."""
    if len(payload) > TUNNEL_PAYLOAD_MAX:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {TUNNEL_PAYLOAD_MAX}")
    return list(payload) + [0] * (TUNNEL_PAYLOAD_MAX - len(payload))


class ObservationSender:
    """Numbers one observer's observations and sends them as TUNNEL messages.

    `mav` is a pymavlink MAVLink object (e.g. connection.mav) with tunnel_send.
    """

    def __init__(self, mav: Any, observer: int, first_seq: int = 0,
                 target_system: int = 0, target_component: int = 0) -> None:
        self.mav = mav
        self.observer = observer
        self.next_seq = first_seq & U32
        self.target_system = target_system
        self.target_component = target_component
        self.sent = 0

    def observations(self, time_ms: int, cells: Sequence[ObservedCell],
                     kind: int = KIND_REPORT) -> list[Observation]:
        obs = split_cells(self.observer, self.next_seq, time_ms, cells, kind)
        self.next_seq = (self.next_seq + len(obs)) & U32
        return obs

    def send(self, time_ms: int, cells: Sequence[ObservedCell],
             kind: int = KIND_REPORT) -> list[Observation]:
        """Send `cells` (any number) in as many TUNNELs as needed; returns what was sent."""
        out = self.observations(time_ms, cells, kind)
        for obs in out:
            self.send_observation(obs)
        return out

    def send_observation(self, obs: Observation) -> None:
        """Send an already numbered observation (e.g. relaying another UAV's)."""
        payload = encode_observation(obs)
        self.mav.tunnel_send(self.target_system, self.target_component,
                             PAYLOAD_TYPE_OBSERVATION, len(payload), tunnel_payload(payload))
        self.sent += 1


@dataclass
class ReceiverStats:
    """What an ObservationReceiver did with its input."""

    accepted: int = 0
    malformed: int = 0
    duplicates: int = 0
    out_of_grid_cells: int = 0
    foreign: int = 0
    """TUNNEL messages with another payload_type (not ours, not an error)."""


@dataclass
class _SeenSeqs:
    top: int = -1
    recent: set[int] = field(default_factory=set)


class ObservationReceiver:
    """Decodes TUNNEL messages into Observations, dropping duplicates by (observer, seq).

    Never raises: malformed input, duplicates and out-of-grid cells are counted in
    `stats`. With `grid_size=(width, height)`, cells outside it are removed from the
    observation (and counted); an observation left without cells is not delivered.
    Sequence numbers more than `window` below an observer's highest are treated as
    duplicates, which bounds memory.
    """

    def __init__(self, grid_size: tuple[int, int] | None = None,
                 on_observation: Callable[[Observation], None] | None = None,
                 payload_type: int = PAYLOAD_TYPE_OBSERVATION, window: int = 65536) -> None:
        self.grid_size = grid_size
        self.on_observation = on_observation
        self.payload_type = payload_type
        self.window = window
        self.stats = ReceiverStats()
        self._seen: dict[int, _SeenSeqs] = {}

    def handle_message(self, msg: Any) -> Observation | None:
        """Feed any received message; returns the new Observation if it was one."""
        try:
            if msg is None or msg.get_type() != "TUNNEL":
                return None
            if int(msg.payload_type) != self.payload_type:
                self.stats.foreign += 1
                return None
            length = int(msg.payload_length)
            raw = bytes(msg.payload)
            if length > len(raw) or length > TUNNEL_PAYLOAD_MAX:
                self.stats.malformed += 1
                return None
            return self.handle_payload(raw[:length])
        except Exception:  # a receive loop must survive anything a peer sends
            log.debug("unusable TUNNEL message", exc_info=True)
            self.stats.malformed += 1
            return None

    def handle_payload(self, payload: bytes) -> Observation | None:
        """Feed one observation payload (TUNNEL.payload[:payload_length])."""
        try:
            obs = decode_observation(payload)
        except Exception as exc:
            log.debug("malformed observation payload: %s", exc)
            self.stats.malformed += 1
            return None
        if not self._first_time(obs.observer, obs.seq):
            self.stats.duplicates += 1
            return None
        if self.grid_size is not None:
            w, h = self.grid_size
            kept = tuple(c for c in obs.cells if c[0][0] < w and c[0][1] < h)
            dropped = len(obs.cells) - len(kept)
            if dropped:
                self.stats.out_of_grid_cells += dropped
                if not kept:
                    return None
                obs = Observation(obs.observer, obs.seq, obs.time_ms, kept, obs.kind)
        self.stats.accepted += 1
        if self.on_observation is not None:
            self.on_observation(obs)
        return obs

    def feed(self, messages: Iterable[Any]) -> list[Observation]:
        """handle_message over many messages; the new observations in order."""
        out = []
        for m in messages:
            obs = self.handle_message(m)
            if obs is not None:
                out.append(obs)
        return out

    def _first_time(self, observer: int, seq: int) -> bool:
        seen = self._seen.setdefault(observer, _SeenSeqs())
        if seq in seen.recent or seq <= seen.top - self.window:
            return False
        seen.recent.add(seq)
        if seq > seen.top:
            seen.top = seq
            if len(seen.recent) > 2 * self.window:
                floor = seen.top - self.window
                seen.recent = {s for s in seen.recent if s > floor}
        return True
