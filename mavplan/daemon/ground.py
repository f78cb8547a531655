"""The ground link: one UDP socket per daemon process, every agent a component on it.

Why one socket: a ground station that answers whoever sent last (pymavlink's udpin, hence
MAVProxy) sends its replies to one address. With one socket per agent, those replies reach
the wrong agent; with one socket for all, every reply reaches this process, and the link
hands each message to the agent it is addressed to (target system and component). Each
agent speaks as component MAV_COMP_ID_ONBOARD_COMPUTER of its vehicle's system with its
own HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER), so QGroundControl and MAVProxy list it next to
the autopilot of that system (docs/parameters.md).

URLs: any number of ``udpout:HOST:PORT`` (where ground stations listen, e.g. 14550) and at
most one ``udpin:HOST:PORT`` (this process listens; it answers every ground station heard
from lately). A thread reads the socket and sends the heartbeats; agents take their
messages with `GroundComponent.poll` from their own thread.
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import threading
import time
from collections import deque
from typing import Any

from mavlink_bridge.connection import DEFAULT_GCS_SYSTEM, MavConnection, parse_url
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.signing import SigningConfig
from mavlink_bridge.udp import bind_udp
from mission_planner.errors import InputError

log = logging.getLogger(__name__)

COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
HEARTBEAT_S = 1.0
PEER_ALIVE_S = 10.0     # a ground station heard on udpin within this long gets our messages
INBOX_LIMIT = 1000


def parse_gcs_urls(urls: list[str]) -> tuple[tuple[str, int] | None, list[tuple[str, int]]]:
    """(address to listen on or None, addresses to send to) of the --gcs URLs.

    Raises
    ------
    InputError
        A URL that is not udpin:/udpout:HOST:PORT, or more than one udpin.
    """
    listen: tuple[str, int] | None = None
    targets: list[tuple[str, int]] = []
    for url in urls:
        try:
            scheme, host, port = parse_url(url)
        except InputError:
            scheme, host, port = "", "", 0
        if scheme not in ("udpin", "udpout", "udp"):
            raise InputError(f"--gcs {url!r}: expected udpout:HOST:PORT (a ground station "
                             "listening there, e.g. udpout:127.0.0.1:14550) or udpin:HOST:PORT")
        try:
            addr = (socket.gethostbyname(host.strip("[]")), port)
        except OSError:
            raise InputError(f"--gcs {url!r}: unknown host {host!r}") from None
        if scheme == "udpout":
            targets.append(addr)
        elif listen is not None:
            raise InputError(f"--gcs {url!r}: only one udpin per process (one ground socket)")
        else:
            listen = addr
    return listen, targets


class _Socket:
    """The shared UDP socket as a mavlink_bridge Transport (writes go to every ground
    station; reads are done by the link's thread)."""

    datagram = True

    def __init__(self, listen: tuple[str, int] | None, targets: list[tuple[str, int]]) -> None:
        bind = listen or ("0.0.0.0" if any(not h.startswith("127.") for h, _ in targets)
                          else "127.0.0.1", 0)
        self.sock = bind_udp(bind, f"--gcs udpin:{bind[0]}:{bind[1]}")
        self.targets = list(targets)
        self.peers: dict[tuple[str, int], float] = {}
        self.sent = 0
        self.received = 0

    def write(self, data: bytes) -> None:
        now = time.monotonic()
        dests = self.targets + [p for p, t in list(self.peers.items())
                                if now - t < PEER_ALIVE_S and p not in self.targets]
        for addr in dests:
            with contextlib.suppress(OSError):   # nobody listening yet: best effort
                self.sock.sendto(data, addr)
                self.sent += 1

    def read(self, timeout: float) -> bytes | None:
        return None

    def now(self) -> float:
        return time.monotonic()

    def close(self) -> None:
        self.sock.close()


class GroundComponent:
    """One agent's identity on the ground link: its messages in, its sends out.

    Sends are serialised with a lock (the link's thread sends the heartbeats)."""

    def __init__(self, link: GroundLink, system_id: int) -> None:
        self.link = link
        self.conn = MavConnection(link.transport, system_id, COMPONENT_ID, link.signing)
        self._lock = threading.Lock()
        self._inbox: deque[Any] = deque(maxlen=INBOX_LIMIT)

    @property
    def system_id(self) -> int:
        return self.conn.system_id

    def set_system_id(self, system_id: int) -> None:
        """The vehicle turned out to have another system id: speak as its component."""
        with self._lock:
            self.conn.system_id = system_id
            self.conn.mav.srcSystem = system_id

    def deliver(self, msg: Any) -> None:
        self._inbox.append(msg)

    def poll(self) -> list[Any]:
        """The messages addressed to this component since the last poll."""
        out: list[Any] = []
        while self._inbox:
            out.append(self._inbox.popleft())
        return out

    def send(self, fn_name: str, *args: Any) -> None:
        """``send("param_value_send", ...)``: any pymavlink ``*_send`` method."""
        with self._lock:
            getattr(self.conn.mav, fn_name)(*args)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """A STATUSTEXT; longer texts go out in 50-character chunks with one id (MAVLink 2
        STATUSTEXT id/chunk_seq)."""
        data = text.encode("utf-8", "replace")
        chunks = [data[i:i + 50] for i in range(0, max(len(data), 1), 50)]
        with self._lock:
            sid = 0 if len(chunks) == 1 else (self.link.next_text_id())
            for k, chunk in enumerate(chunks):
                self.conn.mav.statustext_send(severity, chunk, sid, k)
            if len(chunks) > 1 and len(chunks[-1]) == 50:
                self.conn.mav.statustext_send(severity, b"", sid, len(chunks))

    def heartbeat(self) -> None:
        self.send("heartbeat_send", mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                  mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)


class GroundLink:
    """The process's ground socket, its reader thread and the components on it.

    Parameters
    ----------
    urls
        The --gcs URLs (see `parse_gcs_urls`).
    signing
        Sign every message and accept only signed ones (--key).
    """

    def __init__(self, urls: list[str], signing: SigningConfig | None = None) -> None:
        listen, targets = parse_gcs_urls(urls)
        self.transport = _Socket(listen, targets)
        self.signing = signing
        # one parser for everything that arrives (its id is never used to send)
        self._rx = MavConnection(self.transport, DEFAULT_GCS_SYSTEM, 0, signing)
        self.components: list[GroundComponent] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._text_id = 0
        self.unaddressed = 0

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.transport.sock.getsockname()[:2]
        return str(host), int(port)

    @property
    def stats(self) -> Any:
        """What the socket's parser counted (signing rejections among them)."""
        return self._rx.stats

    def next_text_id(self) -> int:
        self._text_id = self._text_id % 65535 + 1
        return self._text_id

    def component(self, system_id: int) -> GroundComponent:
        c = GroundComponent(self, system_id)
        self.components.append(c)
        return c

    def start(self) -> GroundLink:
        self._thread = threading.Thread(target=self._run, name="ground-link", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.transport.close()

    def _route(self, msg: Any) -> None:
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        if ts is None or tc is None:
            return   # HEARTBEAT, broadcast telemetry: nothing for an agent
        hit = False
        for c in self.components:
            if int(ts) in (0, c.system_id) and int(tc) in (0, COMPONENT_ID):
                c.deliver(msg)
                hit = True
        if not hit:
            self.unaddressed += 1

    def _run(self) -> None:
        next_beat = 0.0
        sock = self.transport.sock
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                for c in list(self.components):
                    c.heartbeat()
                next_beat = now + HEARTBEAT_S
            try:
                ready, _, _ = select.select([sock], [], [], min(0.1, next_beat - now))
            except (OSError, ValueError):
                return
            if not ready:
                continue
            for _ in range(100):
                try:
                    data, addr = sock.recvfrom(65535)
                except BlockingIOError:
                    break
                except OSError:
                    break
                self.transport.received += 1
                self.transport.peers[(str(addr[0]), int(addr[1]))] = time.monotonic()
                for msg in self._rx.feed(data):
                    self._route(msg)


__all__ = ["COMPONENT_ID", "GroundComponent", "GroundLink", "parse_gcs_urls"]
