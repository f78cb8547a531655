"""MAVLink 2 connections with own ids, the patched dialect, optional signing and counters.

Why a wrapper over pymavlink: pymavlink's mavutil does the sockets (udpin/udpout/tcp), but
its parser lets a truncated UDP datagram swallow the next one, raises or hides signing
failures, and has the replay-window flaw (docs/protocol.md#4-signing). `MavConnection` reads raw
datagrams/chunks from a transport, parses them with the dialect of mavlink_bridge.dialect
and counts everything it drops (`ConnectionStats`), never raising on what a peer sends.

Transports: `MavutilTransport` (real sockets via mavutil) and link.SimEndpoint
(in-process, virtual time). Both offer write(bytes), read(timeout) -> bytes | None,
now() -> seconds and close().
"""

from __future__ import annotations

import contextlib
import logging
import re
import select
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import mavlink_bridge  # noqa: F401  (MAVLINK20=1 before mavutil)
from mavlink_bridge.dialect import mavlink, use_with_mavutil
from mavlink_bridge.signing import SignatureGuard, SigningConfig, apply_signing
from mission_planner.errors import InputError

log = logging.getLogger(__name__)

DEFAULT_GCS_SYSTEM = 245   # MAVSDK's GCS default (docs/sitl.md#ports-and-ids)
DEFAULT_GCS_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER

_URL = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):([A-Za-z0-9_.\-]+|\[[0-9a-fA-F:]+\]):(\d{1,5})$")
_SERIAL = re.compile(r"^(/dev/[A-Za-z0-9_./\-]+|COM\d+)(?:,(\d{3,7}))?$")
DEFAULT_BAUD = 57600
BAD_BURST = 256
"""Datagrams without a good message that recv() reads on past its deadline."""


class Transport(Protocol):
    datagram: bool

    def write(self, data: bytes) -> None: ...

    def read(self, timeout: float) -> bytes | None: ...

    def now(self) -> float: ...

    def close(self) -> None: ...


def parse_url(url: str) -> tuple[str, str, int]:
    """(scheme, host, port) of udpin:/udpout:/udp:/tcp:/tcpin: HOST:PORT, or ("serial",
    device, baud) of a serial device (/dev/ttyACM0, /dev/ttyUSB0,57600, COM3,115200);
    InputError if neither."""
    m = _URL.match(url.strip())
    if m and 0 < int(m.group(3)) < 65536:
        return m.group(1), m.group(2), int(m.group(3))
    m = _SERIAL.match(url.strip())
    if m:
        return "serial", m.group(1), int(m.group(2) or DEFAULT_BAUD)
    raise InputError(f"--connect {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
                     "tcp:HOST:PORT or a serial device such as /dev/ttyACM0,57600")


class MavutilTransport:
    """Sockets of a pymavlink mavutil connection, used for raw bytes only."""

    def __init__(self, url: str, source_system: int, source_component: int,
                 clients: list[tuple[str, int]] | None = None) -> None:
        scheme, host, port = parse_url(url)
        mavutil = use_with_mavutil()
        self.url = url
        self.datagram = scheme in ("udpin", "udpout", "udp")
        try:
            if scheme == "serial":
                self.conn: Any = mavutil.mavlink_connection(
                    host, baud=port, source_system=source_system,
                    source_component=source_component)
            else:
                self.conn = mavutil.mavlink_connection(
                    f"{scheme}:{host}:{port}", source_system=source_system,
                    source_component=source_component, retries=1)
        except OSError as exc:
            raise InputError(f"--connect {url}: {exc.strerror or exc}") from exc
        if clients and hasattr(self.conn, "clients"):
            for c in clients:
                self.conn.clients.add(c)
                self.conn.clients_last_alive[c] = time.time()

    def write(self, data: bytes) -> None:
        try:
            self.conn.write(bytes(data))
        except OSError as exc:
            log.debug("send on %s failed: %s", self.url, exc)

    def read(self, timeout: float) -> bytes | None:
        try:
            # mavfile.fd follows tcpin's accepted socket; udp/tcp use their only socket
            ready, _, _ = select.select([self.conn.fd], [], [], max(timeout, 0.0))
            if not ready:
                return None
            data = self.conn.recv(4096)
        except Exception as exc:  # a closed/reset peer must not kill a receive loop
            log.debug("receive on %s failed: %s", self.url, exc)
            return None
        if not data:
            if not self.datagram:  # accept() just happened, or the peer closed: don't spin
                time.sleep(min(max(timeout, 0.0), 0.02))
            return None
        return bytes(data)

    def now(self) -> float:
        return time.monotonic()

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()


@dataclass
class ConnectionStats:
    """What a connection received, and everything it threw away."""

    received: int = 0
    garbage: int = 0
    """Runs of bytes that are not a frame (bad magic)."""
    bad_crc: int = 0
    malformed: int = 0
    """Frames with an inconsistent length, bad flags, undecodable payload."""
    truncated: int = 0
    """Datagrams ending in an incomplete frame."""
    unknown_id: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    signed_unchecked: int = 0
    """Signed frames accepted without a check because this end has no key."""

    @property
    def rejected_signing(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed

    @property
    def dropped(self) -> int:
        return (self.garbage + self.bad_crc + self.malformed + self.truncated + self.unknown_id
                + self.rejected_signing)


class _Writer:
    def __init__(self, transport: Transport) -> None:
        self.transport = transport

    def write(self, data: bytes) -> None:
        self.transport.write(data)


class MavConnection:
    """A MAVLink 2 endpoint with its own system/component id.

    Send with `conn.mav.<message>_send(...)` or `conn.send(msg)`; receive with
    `recv(timeout)`, which returns the next good message or None. Listeners added with
    `add_listener` see every good message as it is parsed (e.g. an ObservationReceiver
    while a mission transfer is running). `feed(data)` parses bytes pushed by a
    callback-driven transport.
    """

    def __init__(self, transport: Transport, system_id: int = DEFAULT_GCS_SYSTEM,
                 component_id: int = DEFAULT_GCS_COMPONENT,
                 signing: SigningConfig | None = None) -> None:
        if not 1 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise InputError(f"system id {system_id} / component id {component_id} out of range")
        self.transport = transport
        self.system_id = system_id
        self.component_id = component_id
        self.mav: Any = mavlink.MAVLink(_Writer(transport), srcSystem=system_id,
                                        srcComponent=component_id)
        self.mav.robust_parsing = True
        self.stats = ConnectionStats()
        self.guard = SignatureGuard(self.mav)
        self.signing = signing
        if signing is not None:
            apply_signing(self.mav, signing)
        self._queue: deque[Any] = deque()
        self._listeners: list[Callable[[Any], None]] = []

    # ---------------------------------------------------------------- sending

    def send(self, msg: Any) -> None:
        self.mav.send(msg)

    # ---------------------------------------------------------------- receiving

    def now(self) -> float:
        return self.transport.now()

    def add_listener(self, fn: Callable[[Any], None]) -> None:
        self._listeners.append(fn)

    def recv(self, timeout: float = 0.0) -> Any | None:
        """Next good message, waiting at most `timeout` seconds (transport clock)."""
        if self._queue:
            return self._queue.popleft()
        deadline = self.now() + timeout
        bad = 0
        while True:
            data = self.transport.read(max(0.0, deadline - self.now()))
            if data:
                self._queue.extend(self.feed(data))
                if self._queue:
                    return self._queue.popleft()
                # nothing good in it (forged, unsigned, garbled): read on, also past the
                # deadline for a while, so that a flood of bad packets cannot starve the
                # good ones queued behind it
                bad += 1
                if self.now() < deadline or bad < BAD_BURST:
                    continue
            if self.now() >= deadline:
                return None

    def recv_match(self, predicate: Callable[[Any], bool], timeout: float) -> Any | None:
        """First message satisfying predicate within timeout (others are dropped)."""
        deadline = self.now() + timeout
        while True:
            msg = self.recv(max(0.0, deadline - self.now()))
            if msg is not None and predicate(msg):
                return msg
            if msg is None and self.now() >= deadline:
                return None

    def feed(self, data: bytes) -> list[Any]:
        """Parse one datagram (or stream chunk); good messages, also given to listeners."""
        out: list[Any] = []
        chunk: bytes = bytes(data)
        mav = self.mav
        if self.transport.datagram and mav.buf_len() == 0:
            kind = self.guard.quick_reject(chunk)
            if kind is not None:
                setattr(self.stats, kind, getattr(self.stats, kind) + 1)
                return out
        while True:
            self.guard.before()
            try:
                msg = mav.parse_char(chunk)
            except Exception as exc:  # robust_parsing should prevent this; be safe
                log.debug("parser error: %s", exc)
                self.stats.malformed += 1
                self._reset_parser()
                break
            chunk = b""
            if msg is None:
                break
            good = self._classify(msg)
            if good:
                out.append(msg)
        if self.transport.datagram and mav.buf_len() > 0:
            self.stats.truncated += 1
            self._reset_parser()
        for msg in out:
            for fn in list(self._listeners):
                try:
                    fn(msg)
                except Exception:
                    log.exception("message listener failed on %s", msg.get_type())
        return out

    def _reset_parser(self) -> None:
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _classify(self, msg: Any) -> bool:
        mid = msg.get_msgId()
        if mid == mavlink.MAVLINK_MSG_ID_BAD_DATA:
            reason = str(getattr(msg, "reason", ""))
            if reason == "Bad prefix":
                self.stats.garbage += 1
            elif "CRC" in reason:
                self.stats.bad_crc += 1
            elif "signature" in reason:
                kind = self.guard.rejected(bytes(msg.data))
                setattr(self.stats, kind, getattr(self.stats, kind) + 1)
            else:
                self.stats.malformed += 1
            return False
        if isinstance(msg, mavlink.MAVLink_unknown):
            self.stats.unknown_id += 1
            return False
        if self.guard.active:
            frame = bytes(msg.get_msgbuf())
            signed_frame = len(frame) > 2 and frame[0] == 0xFD and frame[2] & 0x01
            if signed_frame and not getattr(msg, "_signed", False):
                # pymavlink let a badly signed packet through its allow-unsigned callback
                kind = self.guard.rejected(frame)
                setattr(self.stats, kind, getattr(self.stats, kind) + 1)
                return False
            self.guard.accepted(msg)
        else:
            frame = msg.get_msgbuf()
            if len(frame) > 2 and frame[0] == 0xFD and frame[2] & 0x01:
                self.stats.signed_unchecked += 1
        self.stats.received += 1
        return True

    def close(self) -> None:
        self.transport.close()

    def __enter__(self) -> MavConnection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- helpers

    def wait_heartbeat(self, timeout: float, system_id: int | None = None) -> Any | None:
        """First HEARTBEAT (from system_id if given) within timeout, else None."""
        return self.recv_match(
            lambda m: m.get_type() == "HEARTBEAT"
            and (system_id is None or m.get_srcSystem() == system_id), timeout)


def open_connection(url: str, system_id: int = DEFAULT_GCS_SYSTEM,
                    component_id: int = DEFAULT_GCS_COMPONENT,
                    signing: SigningConfig | None = None,
                    clients: list[tuple[str, int]] | None = None) -> MavConnection:
    """MavConnection over udpin:/udpout:/tcp: URL (InputError on a bad URL)."""
    transport = MavutilTransport(url, system_id, component_id, clients)
    return MavConnection(transport, system_id, component_id, signing)
