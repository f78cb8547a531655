"""Fake link: seeded loss, duplication, reordering, latency, bandwidth and range limits.

Why: the mission client must survive a bad radio link, and the
planner's communication constraints (the paper's future work) need a range limit. The
packet fate model (`LinkModel`) is one deterministic function of the seed and the order
of packets; it drives both

* an in-process, virtual-time network (`SimScheduler`, `sim_pair`): endpoints are
  transports for `connection.MavConnection`, time only advances while a reader waits, so
  hundreds of lossy transfers run in seconds and repeat exactly for a seed; and
* a real UDP proxy between two loopback ports (`UdpLinkProxy`, `mavplan link`).
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import itertools
import logging
import math
import random
import selectors
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from mission_planner.errors import InputError

log = logging.getLogger(__name__)

Position = tuple[float, float]
PositionsFn = Callable[[int], Position | None]
"""Endpoint id -> (east, north) metres, or None if unknown (then the range is not applied)."""


@dataclass(frozen=True)
class LinkConfig:
    """Impairments of one direction of a link (the CLI applies them to both directions)."""

    loss: float = 0.0
    """Probability that a packet is dropped."""
    dup: float = 0.0
    """Probability that a delivered packet arrives twice."""
    reorder: float = 0.0
    """Probability that a packet is held back by `reorder_delay_ms` (later ones overtake it)."""
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    reorder_delay_ms: float = 30.0
    bandwidth_bps: float | None = None
    """Serialisation rate in bits per second (None = unlimited); excess is queued."""
    queue_ms: float = 1000.0
    """With a bandwidth limit, packets that would wait longer than this are dropped."""
    range_m: float | None = None
    """Drop packets between endpoints farther apart than this (needs a positions callback)."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss", "dup", "reorder"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"link {name} {v} is not a probability in [0, 1]")
        for name in ("latency_ms", "jitter_ms", "reorder_delay_ms", "queue_ms"):
            if getattr(self, name) < 0:
                raise ValueError(f"link {name} must be >= 0")
        if self.bandwidth_bps is not None and self.bandwidth_bps <= 0:
            raise ValueError("link bandwidth must be > 0 bits/s")
        if self.range_m is not None and self.range_m <= 0:
            raise ValueError("link range must be > 0 m")

    @property
    def perfect(self) -> bool:
        return (self.loss == self.dup == self.reorder == self.latency_ms == self.jitter_ms == 0
                and self.bandwidth_bps is None and self.range_m is None)


@dataclass
class LinkStats:
    """Counts of one direction."""

    sent: int = 0
    dropped: int = 0
    out_of_range: int = 0
    queue_full: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0
    delayed: int = 0
    """Copies delivered later than sent (latency, jitter, reordering or a bandwidth queue)."""


class LinkModel:
    """The fate of each packet sent in one direction: a list of delivery times."""

    def __init__(self, config: LinkConfig, direction: int = 0, src: int = 0, dst: int = 0,
                 positions: PositionsFn | None = None) -> None:
        self.config = config
        self.rng = random.Random(config.seed * 1_000_003 + direction)
        self.src = src
        self.dst = dst
        self.positions = positions
        self.stats = LinkStats()
        self._busy_until = -math.inf

    def _in_range(self) -> bool:
        if self.config.range_m is None or self.positions is None:
            return True
        a, b = self.positions(self.src), self.positions(self.dst)
        if a is None or b is None:
            return True
        return math.hypot(a[0] - b[0], a[1] - b[1]) <= self.config.range_m

    def transmit(self, size: int, now: float) -> list[float]:
        """Delivery times (seconds, same clock as `now`) of the copies of one packet."""
        c = self.config
        self.stats.sent += 1
        # draw every random number for every packet so a packet's fate does not depend on
        # the fate of the ones before it
        r_loss, r_dup, r_reo, r_jit, r_jit2 = (self.rng.random() for _ in range(5))
        if not self._in_range():
            self.stats.out_of_range += 1
            return []
        if r_loss < c.loss:
            self.stats.dropped += 1
            return []
        start = now
        if c.bandwidth_bps is not None:
            start = max(now, self._busy_until)
            if start - now > c.queue_ms / 1000.0:
                self.stats.queue_full += 1
                return []
            self._busy_until = start + size * 8.0 / c.bandwidth_bps
            start = self._busy_until
        t = start + (c.latency_ms + c.jitter_ms * r_jit) / 1000.0
        if r_reo < c.reorder:
            self.stats.reordered += 1
            t += c.reorder_delay_ms / 1000.0
        times = [t]
        if r_dup < c.dup:
            self.stats.duplicated += 1
            times.append(t + (c.jitter_ms * r_jit2 + 0.1) / 1000.0)
        self.stats.delivered += len(times)
        self.stats.delayed += sum(t > now for t in times)
        return times


# ---------------------------------------------------------------- in-process, virtual time


class SimScheduler:
    """Discrete-event scheduler with a virtual clock (seconds, starts at 0).

    Exactly one party may block (`run_until`); every other party must be driven by
    callbacks (packet arrivals, `call_at` timers). Events at equal times run in the order
    they were scheduled, so a run is a pure function of its inputs.
    """

    def __init__(self) -> None:
        self._now = 0.0
        self._queue: list[tuple[float, int, Callable[[], None]]] = []
        self._counter = itertools.count()

    def now(self) -> float:
        return self._now

    def call_at(self, t: float, fn: Callable[[], None]) -> None:
        heapq.heappush(self._queue, (max(t, self._now), next(self._counter), fn))

    def call_later(self, dt: float, fn: Callable[[], None]) -> None:
        self.call_at(self._now + dt, fn)

    def every(self, period: float, fn: Callable[[], None]) -> None:
        """Call fn every `period` seconds of virtual time, forever."""

        def tick() -> None:
            fn()
            self.call_later(period, tick)

        self.call_later(period, tick)

    def run_until(self, done: Callable[[], bool], deadline: float) -> bool:
        """Run events up to `deadline` or until done() holds; True if done()."""
        while not done():
            if not self._queue or self._queue[0][0] > deadline:
                self._now = max(self._now, deadline)
                return done()
            t, _, fn = heapq.heappop(self._queue)
            self._now = t
            fn()
        return True


class SimEndpoint:
    """One end of an in-process link; a datagram transport for MavConnection.

    Arriving datagrams go to `on_receive` if set (callback-driven parties, such as a fake
    vehicle) or into an inbox that `read` drains while running the scheduler.
    """

    datagram = True

    def __init__(self, scheduler: SimScheduler, name: str = "") -> None:
        self.scheduler = scheduler
        self.name = name
        self.peer: SimEndpoint | None = None
        self.model: LinkModel | None = None
        self.inbox: deque[bytes] = deque()
        self.on_receive: Callable[[bytes], None] | None = None
        self.closed = False

    def now(self) -> float:
        return self.scheduler.now()

    def write(self, data: bytes) -> None:
        if self.closed or self.peer is None:
            return
        peer, payload = self.peer, bytes(data)
        times = [self.now()] if self.model is None else self.model.transmit(len(payload),
                                                                              self.now())
        for t in times:
            self.scheduler.call_at(t, lambda p=payload: peer._arrive(p))  # type: ignore[misc]

    def _arrive(self, data: bytes) -> None:
        if self.closed:
            return
        if self.on_receive is not None:
            self.on_receive(data)
        else:
            self.inbox.append(data)

    def read(self, timeout: float) -> bytes | None:
        if not self.inbox:
            self.scheduler.run_until(lambda: bool(self.inbox), self.now() + max(timeout, 0.0))
        return self.inbox.popleft() if self.inbox else None

    def close(self) -> None:
        self.closed = True


def sim_pair(config: LinkConfig | None = None, back: LinkConfig | None = None,
             scheduler: SimScheduler | None = None, ids: tuple[int, int] = (0, 1),
             positions: PositionsFn | None = None) -> tuple[SimScheduler, SimEndpoint,
                                                              SimEndpoint]:
    """Two connected endpoints; `config` a->b, `back` b->a (default: same as config)."""
    sched = scheduler or SimScheduler()
    a, b = SimEndpoint(sched, "a"), SimEndpoint(sched, "b")
    a.peer, b.peer = b, a
    cfg_ab = config or LinkConfig()
    cfg_ba = back or cfg_ab
    a.model = LinkModel(cfg_ab, 0, ids[0], ids[1], positions)
    b.model = LinkModel(cfg_ba, 1, ids[1], ids[0], positions)
    return sched, a, b


# ---------------------------------------------------------------- UDP proxy, real time


@dataclass(order=True)
class _Pending:
    due: float
    order: int
    sock: socket.socket = field(compare=False)
    data: bytes = field(compare=False)
    addr: tuple[str, int] = field(compare=False)


class UdpLinkProxy:
    """Forward UDP between `listen` and `to` through a LinkModel in each direction.

    Datagrams arriving on `listen` go to `to` from a second, ephemeral socket; datagrams
    arriving on that socket go back to the last sender seen on `listen`. So a client
    pointed at `listen` talks to the server at `to` through the impairments, and each
    side replies to the source address it saw, as MAVSDK and PX4 do (docs/sitl.md#ports-and-ids).
    One thread; `start()`/`stop()` or use it as a context manager.
    """

    def __init__(self, listen: tuple[str, int], to: tuple[str, int],
                 config: LinkConfig | None = None, back: LinkConfig | None = None,
                 positions: PositionsFn | None = None, ids: tuple[int, int] = (0, 1)) -> None:
        cfg = config or LinkConfig()
        self.forward = LinkModel(cfg, 0, ids[0], ids[1], positions)
        self.backward = LinkModel(back or cfg, 1, ids[1], ids[0], positions)
        self.to = to
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._listen.bind(listen)
        self._out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._out.bind((listen[0], 0))
        self._wake_r, self._wake_w = socket.socketpair()
        self._client: tuple[str, int] | None = None
        self._pending: list[_Pending] = []
        self._order = itertools.count()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.forwarded = 0

    @property
    def listen_address(self) -> tuple[str, int]:
        host, port = self._listen.getsockname()[:2]
        return str(host), int(port)

    def start(self) -> UdpLinkProxy:
        self._thread = threading.Thread(target=self._run, name="udp-link-proxy", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None:
            self._thread.join(timeout=5)
        for s in (self._listen, self._out, self._wake_r, self._wake_w):
            s.close()

    def __enter__(self) -> UdpLinkProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _schedule(self, model: LinkModel, sock: socket.socket, data: bytes,
                  addr: tuple[str, int]) -> None:
        now = time.monotonic()
        for t in model.transmit(len(data), now):
            heapq.heappush(self._pending, _Pending(t, next(self._order), sock, data, addr))

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._listen, selectors.EVENT_READ, "listen")
        sel.register(self._out, selectors.EVENT_READ, "out")
        sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                while self._pending and self._pending[0].due <= now:
                    p = heapq.heappop(self._pending)
                    try:
                        p.sock.sendto(p.data, p.addr)
                        self.forwarded += 1
                    except OSError as exc:  # peer not there (yet): like a radio, drop
                        log.debug("proxy send to %s failed: %s", p.addr, exc)
                timeout = 0.5
                if self._pending:
                    timeout = max(0.0, min(timeout, self._pending[0].due - time.monotonic()))
                for key, _ in sel.select(timeout):
                    if key.data == "wake":
                        return
                    sock: socket.socket = key.fileobj  # type: ignore[assignment]
                    try:
                        data, addr = sock.recvfrom(65536)
                    except OSError:
                        continue
                    if key.data == "listen":
                        self._client = (str(addr[0]), int(addr[1]))
                        self._schedule(self.forward, self._out, data, self.to)
                    elif self._client is not None:
                        self._schedule(self.backward, self._listen, data, self._client)
        finally:
            sel.close()


# ---------------------------------------------------------------- CLI glue


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """The --link-* flags shared by `mavplan link`, `mavplan sitl` and `mavplan replan`."""
    g = parser.add_argument_group("link emulation")
    g.add_argument("--link-loss", type=float, default=0.0, metavar="P",
                   help="packet loss probability, each way (default 0)")
    g.add_argument("--link-dup", type=float, default=0.0, metavar="P",
                   help="duplication probability, each way (default 0)")
    g.add_argument("--link-reorder", type=float, default=0.0, metavar="P",
                   help="probability that a packet is delayed past later ones (default 0)")
    g.add_argument("--link-latency-ms", type=float, default=0.0, metavar="MS",
                   help="one-way latency in ms (default 0)")
    g.add_argument("--link-jitter-ms", type=float, default=0.0, metavar="MS",
                   help="uniform extra latency 0..MS (default 0)")
    g.add_argument("--link-bandwidth", type=float, default=None, metavar="BPS",
                   help="bandwidth limit in bits/s, each way (default unlimited)")
    g.add_argument("--link-range", type=float, default=None, metavar="M",
                   help="drop packets between vehicles farther apart than M metres")
    if not any(a.dest == "seed" for a in parser._actions):
        g.add_argument("--seed", type=int, default=0, help="random seed (default 0)")


def link_config_from_args(args: argparse.Namespace) -> LinkConfig:
    """LinkConfig from the flags of add_link_arguments; InputError naming a bad flag."""
    flags = {"loss": "--link-loss", "dup": "--link-dup", "reorder": "--link-reorder"}
    for attr, flag in flags.items():
        v = getattr(args, f"link_{attr}")
        if not 0.0 <= v <= 1.0:
            raise InputError(f"{flag} {v}: must be a probability between 0 and 1")
    for attr, flag in (("latency_ms", "--link-latency-ms"), ("jitter_ms", "--link-jitter-ms")):
        if getattr(args, f"link_{attr}") < 0:
            raise InputError(f"{flag}: must be >= 0")
    if args.link_bandwidth is not None and args.link_bandwidth <= 0:
        raise InputError("--link-bandwidth: must be > 0 bits/s")
    if args.link_range is not None and args.link_range <= 0:
        raise InputError("--link-range: must be > 0 m")
    return LinkConfig(loss=args.link_loss, dup=args.link_dup, reorder=args.link_reorder,
                      latency_ms=args.link_latency_ms, jitter_ms=args.link_jitter_ms,
                      bandwidth_bps=args.link_bandwidth, range_m=args.link_range,
                      seed=int(getattr(args, "seed", 0) or 0))
