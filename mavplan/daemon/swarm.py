"""The swarm link: every agent's UDP socket on loopback, each message sent to every peer.

Optionally through the fake link (mavlink_bridge.link.LinkModel, one per peer and
direction): a message is then dropped, delayed, duplicated or reordered as configured,
with deliveries kept in a small timer heap that every read and write flushes.
"""

from __future__ import annotations

import contextlib
import heapq
import select
import socket
import time
from dataclasses import dataclass

from mavlink_bridge.link import LinkConfig, LinkModel


@dataclass
class SwarmStats:
    sent_packets: int = 0
    sent_bytes: int = 0
    received_packets: int = 0
    received_bytes: int = 0


class SwarmTransport:
    """A mavlink_bridge Transport: write() goes to every peer, read() returns one datagram."""

    datagram = True

    def __init__(self, bind: tuple[str, int], peers: list[tuple[str, int]],
                 link: LinkConfig | None = None, index: int = 0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.peers = list(peers)
        self.stats = SwarmStats()
        self._models: dict[tuple[str, int], LinkModel] | None = None
        if link is not None and not link.perfect:
            self._models = {
                p: LinkModel(LinkConfig(**{**link.__dict__, "seed": link.seed * 7919 + index
                                           * 131 + k}), direction=k)
                for k, p in enumerate(self.peers)}
        self.only: tuple[str, int] | None = None  # unicast to this peer while set
        self._pending: list[tuple[float, int, tuple[str, int], bytes]] = []
        self._counter = 0

    def now(self) -> float:
        return time.monotonic()

    def _send(self, addr: tuple[str, int], data: bytes) -> None:
        # a peer not (yet) listening: datagrams are best effort
        with contextlib.suppress(OSError):
            self.sock.sendto(data, addr)

    def flush(self) -> None:
        now = self.now()
        while self._pending and self._pending[0][0] <= now:
            _, _, addr, data = heapq.heappop(self._pending)
            self._send(addr, data)

    def write(self, data: bytes) -> None:
        self.stats.sent_packets += 1
        self.stats.sent_bytes += len(data)
        now = self.now()
        for p in ([self.only] if self.only is not None else self.peers):
            if self._models is None:
                self._send(p, data)
                continue
            model = self._models.get(p)
            if model is None:
                self._send(p, data)
                continue
            for t in model.transmit(len(data), now):
                self._counter += 1
                heapq.heappush(self._pending, (t, self._counter, p, data))
        self.flush()

    def read(self, timeout: float) -> bytes | None:
        self.flush()
        deadline = self.now() + max(timeout, 0.0)
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
                self.stats.received_packets += 1
                self.stats.received_bytes += len(data)
                return data
            except BlockingIOError:
                pass
            except OSError:
                return None
            now = self.now()
            if now >= deadline:
                return None
            wait = deadline - now
            if self._pending:
                wait = min(wait, max(0.0, self._pending[0][0] - now))
            select.select([self.sock], [], [], wait)
            self.flush()

    def close(self) -> None:
        # deliver what the emulated link still holds, then close
        end = self.now() + 0.2
        while self._pending and self.now() < end:
            self.flush()
            time.sleep(0.005)
        self.sock.close()
