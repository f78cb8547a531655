"""The swarm link: every agent's UDP socket, each message sent to every peer (or one).

Optionally through the fake link (mavlink_bridge.link.LinkModel, one per peer and
direction): a message is then dropped, delayed, duplicated or reordered as configured,
with deliveries kept in a small timer heap that every read and write flushes. In a
lockstep run of a scenario with a `[comms]` table, observations go through that link
model instead, on simulated time (comms_link.py).
"""

from __future__ import annotations

import contextlib
import heapq
import select
import time
from collections.abc import Callable
from dataclasses import dataclass

from mavlink_bridge import lockstep as ls
from mavlink_bridge import planner_share
from mavlink_bridge.connection import MavConnection
from mavlink_bridge.link import LinkConfig, LinkModel
from mavlink_bridge.observations import (
    KIND_SHARED,
    PAYLOAD_TYPE_OBSERVATION,
    Observation,
    ObservationSender,
    encode_observation,
    tunnel_payload,
)
from mavlink_bridge.signing import SigningConfig
from mavlink_bridge.udp import bind_udp
from mavplan.daemon.comms_link import LockstepComms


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
        self.sock = bind_udp(bind, f"--swarm-bind {bind[0]}:{bind[1]}", rcvbuf=4 << 20)
        self.peers = list(peers)
        self.stats = SwarmStats()
        self._models: dict[tuple[str, int], LinkModel] | None = None
        if link is not None and not link.perfect:
            self._models = {
                p: LinkModel(LinkConfig(**{**link.__dict__, "seed": link.seed * 7919 + index
                                           * 131 + k}), direction=k)
                for k, p in enumerate(self.peers)}
        self._pending: list[tuple[float, int, tuple[str, int], bytes]] = []
        self._counter = 0
        self.on_flush: Callable[[], None] | None = None   # more to send at every flush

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
        if self.on_flush is not None:
            self.on_flush()

    def fileno(self) -> int:
        return self.sock.fileno()

    def next_due(self) -> float | None:
        """When the next delayed datagram of the fake link is due (monotonic), if any."""
        return self._pending[0][0] if self._pending else None

    def send_now(self, peer: tuple[str, int], data: bytes) -> None:
        """To one peer, past the fake link (the caller's link model decided already)."""
        self.stats.sent_packets += 1
        self.stats.sent_bytes += len(data)
        self._send(peer, data)

    def write(self, data: bytes) -> None:
        """To every peer."""
        self._write(self.peers, data)

    def write_to(self, peer: tuple[str, int], data: bytes) -> None:
        """To one peer only (a resend that only it lacks)."""
        self._write([peer], data)

    def _write(self, peers: list[tuple[str, int]], data: bytes) -> None:
        self.stats.sent_packets += 1
        self.stats.sent_bytes += len(data)
        now = self.now()
        for p in peers:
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


class SwarmLink:
    """One agent's MAVLink endpoint on the swarm: broadcast, or unicast to a peer by id."""

    def __init__(self, transport: SwarmTransport, peers: dict[int, tuple[str, int]],
                 agent_id: int, component_id: int, signing: SigningConfig | None) -> None:
        self.transport = transport
        self.peers = dict(peers)
        self.agent_id = agent_id
        self.conn = MavConnection(transport, system_id=agent_id, component_id=component_id,
                                  signing=signing)
        self.sender = ObservationSender(self.conn.mav, observer=agent_id)
        self.comms: LockstepComms | None = None

    def attach_comms(self, comms: LockstepComms) -> None:
        """Send observations over the scenario's link model (lockstep, simulated time)."""
        self.comms = comms
        self.transport.on_flush = self._release

    def share(self, obs: Observation) -> None:
        """An observation to every peer, as the same (observer, seq)."""
        if self.comms is not None:
            self.comms.share(self.agent_id, obs)
            return
        self.sender.send_observation(
            Observation(obs.observer, obs.seq, obs.time_ms, obs.cells, KIND_SHARED))

    def resend(self, peer: int, observations: list[Observation]) -> None:
        """Observations to one peer only (packed and signed as every other message).
        Over a `[comms]` link model nothing is resent: the model decides what gets
        through (its recovery included)."""
        addr = self.peers.get(peer)
        if addr is None or self.comms is not None:
            return
        for obs in observations:
            self.transport.write_to(addr, self._pack(obs))

    def _pack(self, obs: Observation) -> bytes:
        mav = self.conn.mav
        payload = encode_observation(
            Observation(obs.observer, obs.seq, obs.time_ms, obs.cells, KIND_SHARED))
        msg = mav.tunnel_encode(0, 0, PAYLOAD_TYPE_OBSERVATION, len(payload),
                                tunnel_payload(payload))
        buf: bytes = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return buf

    def _release(self) -> None:
        assert self.comms is not None
        for receiver, obs in self.comms.release(self.agent_id):
            addr = self.peers.get(receiver)
            if addr is not None:
                self.transport.send_now(addr, self._pack(obs))

    def send_digest(self, digest: ls.Digest) -> None:
        for payload in ls.encode_digests(digest):
            n, data = ls.tunnel_fields(payload)
            self.conn.mav.tunnel_send(0, 0, ls.PAYLOAD_TYPE_DIGEST, n, data)

    def send_planner(self, settings: planner_share.SharedSettings) -> None:
        """Fleet-wide planner settings to every peer (docs/parameters.md)."""
        n, data = ls.tunnel_fields(planner_share.encode(settings))
        self.conn.mav.tunnel_send(0, 0, planner_share.PAYLOAD_TYPE_PLANNER, n, data)

    def close(self) -> None:
        self.conn.close()
