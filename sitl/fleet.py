"""Many simulated vehicles in one process, one thread, one selector over all their sockets.

Vehicle i (0-based index in scenario.fleet.uavs) has MAVLink system id i + 1 and, as PX4
SITL instance i (docs/sitl.md#ports-and-ids), one UDP socket bound to 127.0.0.1:(14580 + i)
that sends to 127.0.0.1:(14540 + i). `base_port` moves the local ports to base_port + i and
the remote ones to base_port - 40 + i (the same offset as PX4's), unless `remote_base_port`
is given. Like PX4, a vehicle latches onto the address of the first datagram it receives
and answers there from then on.

Simulated time advances in fixed steps of `dt` (default 20 ms) and is paced to `speedup`
times wall time; physics, sensing, telemetry schedules and lethal draws depend only on
simulated time and the seed, so a run is deterministic for a seed given the same commands.
If the machine cannot keep up, simulated time falls behind instead of skipping steps
(`achieved_speedup()` reports the real factor). The mission protocol's timers (250 ms
re-request, 5 s abort) run on the wall clock by default (`protocol_clock="wall"`, what a
non-lockstep PX4 does and what a real-time GCS on the other end expects), or on simulated
time (`"sim"`).

An optional fake link (mavlink_bridge.link.LinkModel) impairs every datagram each way.
With `gcs_base_port`, every vehicle also has PX4's GCS link: a second socket bound to
gcs_base_port + i (PX4: 18570 + i) that sends to QGroundControl's 14550; it carries the same
stream as the API link (GCS software ignores messages addressed to others) and accepts
commands and plan transfers too (one transfer at a time across both, as PX4).

Each vehicle has an autopilot personality (`autopilot`, one entry for all or one per
vehicle: PX4 by default, or ArduCopter, sitl/ardupilot.py); with `sensor` off no vehicle
sends sensor reports (for clients that sense on their own).

With `signing_key` (docs/protocol.md#4-signing) every vehicle signs everything it sends, on both
links, and drops unsigned, badly signed and replayed packets (counted in
`vehicle.stats.signing`); see sitl/wire.py.
"""

from __future__ import annotations

import contextlib
import errno
import heapq
import logging
import math
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from mavlink_bridge.link import LinkConfig, LinkModel
from mission_planner.geodesy import georef_for
from mission_planner.scenario import Scenario
from sitl.flight_models import MODELS, ModelParams
from sitl.lockstep import FleetLockstep
from sitl.personality import AUTOPILOT_NAMES
from sitl.vehicle import Vehicle, VehicleOptions

log = logging.getLogger(__name__)

LOCAL_BASE_PORT = 14580
REMOTE_OFFSET = -40  # 14580 + i -> 14540 + i
GCS_BASE_PORT = 18570  # PX4's GCS link: 18570 + i -> 14550
GCS_PORT = 14550
HOST = "127.0.0.1"


@dataclass(frozen=True)
class FleetOptions:
    model: str = "ideal"
    speedup: float = 1.0
    seed: int = 0
    base_port: int = LOCAL_BASE_PORT
    remote_base_port: int | None = None
    local_ports: tuple[int, ...] | None = None   # explicit per vehicle (0 = ephemeral)
    remote_ports: tuple[int, ...] | None = None
    host: str = HOST
    remote_host: str = HOST
    lethal: bool = False
    telemetry: bool = True
    telemetry_cap_hz: float | None = None
    dt: float = 0.02
    protocol_clock: str = "wall"
    retry_s: float = 0.25
    timeout_s: float = 5.0
    adaptive_retry: bool = True  # PX4 vehicles: re-request after an RTO <= retry_s (False: PX4)
    link: LinkConfig | None = None
    model_params: ModelParams | None = None
    max_steps_per_batch: int = 200
    max_batch_wall_s: float = 0.01  # physics between two socket polls, at most
    gcs_base_port: int | None = None  # also a GCS link: bind gcs_base_port + i ...
    gcs_remote: tuple[str, int] = (HOST, GCS_PORT)  # ... sending to QGroundControl's port
    lockstep: bool = False  # hold simulated time at each event until every agent acks
    lockstep_resend_s: float = 0.25  # wall time between re-sends of an unacknowledged STEP
    flush_interval_s: float = 0.005  # wall time between periodic sends (replies go at once)
    signing_key: bytes | None = field(default=None, repr=False)  # MAVLink 2 signing, 32 B
    signing_link_id: int = 0  # the link id every vehicle signs with
    autopilot: tuple[str, ...] = ("px4",)  # per vehicle ("px4" / "ardupilot"), or one for all
    sensor: bool = True  # vehicles send their sensor reports (TUNNEL observations)
    # ArduPilot: simulated seconds from boot to GPS / EKF ready (inf: never), one or per vehicle
    ready_after_s: float | tuple[float, ...] = 5.0

    def __post_init__(self) -> None:
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes (docs/protocol.md#4-signing)")
        if not 0 <= self.signing_link_id <= 255:
            raise ValueError(f"signing_link_id {self.signing_link_id}: must be 0..255")
        if self.model not in MODELS:
            raise ValueError(f"model {self.model!r}: choose from {', '.join(MODELS)}")
        if not (math.isfinite(self.speedup) and self.speedup > 0):
            raise ValueError(f"speedup {self.speedup}: must be > 0")
        if not (0 < self.dt <= 1.0):
            raise ValueError(f"dt {self.dt}: must be in (0, 1] s")
        if self.protocol_clock not in ("wall", "sim"):
            raise ValueError("protocol_clock must be 'wall' or 'sim'")
        bad = [a for a in self.autopilot if a not in AUTOPILOT_NAMES]
        if bad or not self.autopilot:
            raise ValueError(f"autopilot {bad[0] if bad else ''!r}: choose from "
                             f"{', '.join(AUTOPILOT_NAMES)}")

    def ready_after_of(self, i: int, n: int) -> float:
        """Vehicle i's boot-to-ready time: one value for all, or one each."""
        r = self.ready_after_s
        if isinstance(r, tuple):
            if len(r) not in (1, n):
                raise ValueError(f"ready_after_s: {len(r)} entries for {n} vehicles")
            return r[0] if len(r) == 1 else r[i]
        return r

    def boot_s(self, n: int) -> float:
        """Simulated seconds until every vehicle of n that boots (ArduPilot: GPS, EKF) is
        ready to arm; lockstep's step 0 holds time only after that. A vehicle that never
        gets ready is not waited for."""
        return max((r for i in range(n) if self.autopilot_of(i, n) == "ardupilot"
                    and math.isfinite(r := self.ready_after_of(i, n))), default=0.0)

    def autopilot_of(self, i: int, n: int) -> str:
        """The autopilot of vehicle i (0-based) of n: one entry for all, or one each."""
        if len(self.autopilot) == 1:
            return self.autopilot[0]
        if len(self.autopilot) != n:
            raise ValueError(f"autopilot: {len(self.autopilot)} entries for {n} vehicles "
                             "(give one for all, or one per vehicle)")
        return self.autopilot[i]


@dataclass
class FleetStats:
    ticks: int = 0
    tx_datagrams: int = 0
    tx_errors: int = 0
    rx_datagrams: int = 0
    link_dropped: int = 0
    wall_started: float = 0.0
    sim_started: float = 0.0
    samples: list[tuple[float, float]] = field(default_factory=list)  # (wall, sim)


class Fleet:
    """One vehicle per UAV of `scenario`; run with start()/stop() (thread) or run()."""

    def __init__(self, scenario: Scenario, options: FleetOptions | None = None,
                 **kw: object) -> None:
        if options is None:
            options = FleetOptions(**kw)  # type: ignore[arg-type]
        elif kw:
            raise TypeError("give either options or keyword arguments")
        self.scenario = scenario
        self.opts = opts = options
        hb = min(1.0, opts.speedup)  # >= 1 Hz in wall time too, so no GCS times out
        vopts = VehicleOptions(model=opts.model, seed=opts.seed, lethal=opts.lethal,
                               telemetry=opts.telemetry, telemetry_cap_hz=opts.telemetry_cap_hz,
                               heartbeat_interval_s=hb, retry_s=opts.retry_s,
                               timeout_s=opts.timeout_s, adaptive_retry=opts.adaptive_retry,
                               model_params=opts.model_params,
                               signing_key=opts.signing_key,
                               signing_link_id=opts.signing_link_id, sensor=opts.sensor)
        nv = len(scenario.fleet.uavs)
        self.vehicles = [Vehicle(scenario, u, i + 1,
                                 replace(vopts, autopilot=opts.autopilot_of(i, nv),
                                         ready_after_s=opts.ready_after_of(i, nv)))
                         for i, u in enumerate(scenario.fleet.uavs)]
        self.georef = georef_for(scenario.grid)
        n = len(self.vehicles)
        local = list(opts.local_ports) if opts.local_ports is not None else [
            opts.base_port + i for i in range(n)]
        if opts.remote_ports is not None:
            remote = list(opts.remote_ports)
        else:
            rb = (opts.remote_base_port if opts.remote_base_port is not None
                  else opts.base_port + REMOTE_OFFSET)
            remote = [rb + i for i in range(n)]
        if len(local) != n or len(remote) != n:
            raise ValueError(f"need {n} local and remote ports, got {len(local)}/{len(remote)}")
        self.n = n
        gcs = ([] if opts.gcs_base_port is None else
               [opts.gcs_base_port + i if opts.gcs_base_port else 0 for i in range(n)])
        self.socks: list[socket.socket] = []  # API link sockets, then GCS link sockets
        try:
            for p in local + gcs:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.setblocking(False)
                with contextlib.suppress(OSError):
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
                s.bind((opts.host, p))
                self.socks.append(s)
        except OSError:
            for s in self.socks:
                s.close()
            raise
        self.local_ports = [s.getsockname()[1] for s in self.socks[:n]]
        self.gcs_ports = [s.getsockname()[1] for s in self.socks[n:]]
        self.remote: list[tuple[str, int]] = [(opts.remote_host, p) for p in remote]
        self.remote += [opts.gcs_remote] * len(gcs)
        self._latched = [False] * len(self.socks)
        self.t = 0.0
        self.stats = FleetStats()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._calls: list[Callable[[], None]] = []
        self._closed = False
        self._links: list[tuple[LinkModel, LinkModel]] | None = None
        if opts.link is not None and not opts.link.perfect:
            self._links = [(LinkModel(opts.link, 2 * i), LinkModel(opts.link, 2 * i + 1))
                           for i in range(n)]
        self._delayed: list[tuple[float, int, int, bool, bytes]] = []
        self._dseq = 0
        self._wall0 = 0.0
        self._sim0 = 0.0
        self.lockstep = FleetLockstep(self.vehicles, opts.lockstep_resend_s)
        for i, v in enumerate(self.vehicles):
            self.lockstep.attach(i, v)
            v.nav.pause_on_event = opts.lockstep

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> Fleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> Fleet:
        """Run the loop in a daemon thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self.run, name="sitl-fleet", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop and close every socket (idempotent)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for s in self.socks:
            with contextlib.suppress(OSError):
                s.close()

    def request_stop(self) -> None:
        """Ask the loop to end (safe from a signal handler)."""
        self._stop.set()

    def call_soon(self, fn: Callable[[], None]) -> None:
        """Run fn in the loop thread between two steps (thread-safe)."""
        with self._lock:
            self._calls.append(fn)

    def reboot(self, i: int) -> Vehicle:
        """Replace vehicle i (0-based) by a freshly booted one: same options, disarmed on
        the ground at its start, keeping its stored plans (autopilots keep missions across
        a reboot). Call from the loop thread (call_soon)."""
        old = self.vehicles[i]
        v = Vehicle(self.scenario, old.uav, old.sysid, old.opts)
        v.nav.pause_on_event = self.opts.lockstep
        for mtype, plan in old.server.plans.items():
            v.server.plans[mtype] = plan
            if plan.items:
                v.on_plan(plan, 0)
        self.vehicles[i] = v
        self.lockstep.attach(i, v)
        return v

    # ------------------------------------------------------------------ the loop
    def run(self, until: Callable[[Fleet], bool] | None = None,
            max_sim_s: float | None = None, max_wall_s: float | None = None) -> None:
        """Serve until stop(), `until(fleet)` is true, or a time limit passes."""
        sel = selectors.DefaultSelector()
        for i, s in enumerate(self.socks):
            sel.register(s, selectors.EVENT_READ, i)
        opts = self.opts
        dt = opts.dt
        lockstep = self.lockstep
        self._wall0 = time.perf_counter()
        self._sim0 = self.t
        self.stats.wall_started, self.stats.sim_started = self._wall0, self.t
        next_sample = self._wall0
        last_flush = self._wall0
        # the first whole physics step at or after max_sim_s (a limit below one step
        # still runs one step, and the loop ends)
        limit = None if max_sim_s is None else self._sim0 + max(
            1, math.ceil(max_sim_s / dt - 1e-9)) * dt
        try:
            while not self._stop.is_set():
                now = time.perf_counter()
                if now >= next_sample:
                    self.stats.samples.append((now, self.t))
                    next_sample = now + 0.5
                if opts.lockstep:
                    target = lockstep.target(now, self.t)
                    boot = opts.boot_s(len(self.vehicles)) if lockstep.step < 0 else 0.0
                    if boot > 0.0 and self.t <= boot:
                        target = boot + dt  # boot first: no agent can start before
                    elif lockstep.step < 0:
                        lockstep.issue(now, self.t)  # step 0: everyone on the ground
                        target = self.t
                else:
                    target = self._sim0 + (now - self._wall0) * opts.speedup
                if limit is not None:
                    target = min(target, limit)
                n = 0
                behind = False
                while self.t + dt <= target + 1e-9:
                    self._tick(now)
                    n += 1
                    if opts.lockstep and lockstep.event:
                        lockstep.issue(now, self.t)
                        break
                    # serve the sockets at least every few ms, however far behind we are
                    if (n >= opts.max_steps_per_batch
                            or time.perf_counter() - now > opts.max_batch_wall_s):
                        behind = True
                        break
                if opts.lockstep and lockstep.waiting:
                    lockstep.keepalive(now)
                self._run_calls()
                if now - last_flush >= opts.flush_interval_s:
                    self._flush(now, True)
                    last_flush = now
                else:
                    self._flush(now, False)
                self._deliver_delayed(time.perf_counter())
                if until is not None and until(self):
                    break
                if limit is not None and self.t >= limit - 1e-9:
                    break
                if max_wall_s is not None and now - self._wall0 >= max_wall_s:
                    break
                if opts.lockstep:
                    wait = 0.05 if lockstep.waiting else (
                        max(0.0, self.t + dt - target) if lockstep.all_finished else 0.0)
                else:
                    wait = 0.0 if behind else max(
                        0.0, (self.t + dt - target) / opts.speedup)
                if self._delayed:
                    wait = min(wait, max(0.0, self._delayed[0][0] - time.perf_counter()))
                wait = min(wait, 0.05)
                for key, _ in sel.select(wait):
                    self._recv_all(int(key.data), time.perf_counter())
        finally:
            self.stats.samples.append((time.perf_counter(), self.t))
            sel.close()

    def _tick(self, now_wall: float) -> None:
        proto = now_wall if self.opts.protocol_clock == "wall" else self.t
        t, dt = self.t, self.opts.dt
        alive = [v for v in self.vehicles if v.alive]
        if self.opts.lockstep:
            dt = self.lockstep.tick_s(t, dt)
            before = self.lockstep.before_tick(alive)
        for v in alive:
            v.step(t, dt, proto)
        self.t = t + dt
        if self.opts.lockstep:
            self.lockstep.after_tick(alive, before, self.t)
        self.stats.ticks += 1
        if not alive:
            return
        for v in alive:
            la, lo = v.latlon_fast()
            v.streams.emit_due(la, lo)

    def _run_calls(self) -> None:
        if not self._calls:
            return
        with self._lock:
            calls, self._calls = self._calls, []
        for fn in calls:
            try:
                fn()
            except Exception:
                log.exception("fleet call failed")

    def _flush(self, now: float, all_: bool = True) -> None:
        for i, v in enumerate(self.vehicles):
            if not (all_ or v.out.urgent):
                continue
            dgrams = v.take_datagrams()
            if not dgrams:
                continue
            if self.gcs_ports:  # the GCS link carries the same stream (no impairment)
                self._send(self.n + i, dgrams)
            if self._links is not None:
                model = self._links[i][0]
                for d in dgrams:
                    times = model.transmit(len(d), now)
                    if not times:
                        self.stats.link_dropped += 1
                    for t in times:
                        self._push_delayed(t, i, True, d)
                continue
            self._send(i, dgrams)

    def _send(self, i: int, dgrams: list[bytes]) -> None:
        sock, addr = self.socks[i], self.remote[i]
        for d in dgrams:
            try:
                sock.sendto(d, addr)
                self.stats.tx_datagrams += 1
            except OSError as exc:
                # nobody listening (ICMP refused), or a full buffer: UDP drops, so do we
                if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                    log.debug("sendto %s failed: %s", addr, exc)
                self.stats.tx_errors += 1

    def _push_delayed(self, t: float, i: int, outgoing: bool, data: bytes) -> None:
        self._dseq += 1
        heapq.heappush(self._delayed, (t, self._dseq, i, outgoing, data))

    def _deliver_delayed(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            _, _, i, outgoing, data = heapq.heappop(self._delayed)
            if outgoing:
                self._send(i, [data])
            else:
                self.vehicles[i].receive(data, self._proto_now(now))

    def _proto_now(self, now_wall: float) -> float:
        return now_wall if self.opts.protocol_clock == "wall" else self.t

    def _recv_all(self, k: int, now: float) -> None:
        """Read socket k: the API link of vehicle k, or the GCS link of vehicle k - n."""
        sock = self.socks[k]
        i = k % self.n
        for _ in range(256):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. ICMP port unreachable reported on a later call
            self.stats.rx_datagrams += 1
            if not self._latched[k]:
                self._latched[k] = True
                if addr != self.remote[k]:
                    log.info("vehicle %d: answering %s:%d", i + 1, addr[0], addr[1])
                self.remote[k] = (addr[0], addr[1])
            if self._links is not None and k < self.n:
                times = self._links[i][1].transmit(len(data), now)
                if not times:
                    self.stats.link_dropped += 1
                for t in times:
                    self._push_delayed(t, i, False, data)
                continue
            self.vehicles[i].receive(data, self._proto_now(now))

    # ------------------------------------------------------------------ reporting
    def achieved_speedup(self, since_wall: float | None = None) -> float:
        """Simulated seconds per wall second, over the whole run or since a wall time."""
        samples = list(self.stats.samples)
        if not samples:
            return 0.0
        if since_wall is not None:
            recent = [s for s in samples if s[0] >= since_wall]
            if len(recent) >= 2:
                samples = recent
        w0, s0 = samples[0]
        w1, s1 = samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0

    def ports(self) -> list[tuple[int, int, tuple[str, int]]]:
        """(system id, local port, remote address) per vehicle."""
        return [(v.sysid, p, r) for v, p, r in zip(self.vehicles, self.local_ports,
                                                   self.remote[:self.n], strict=True)]

    def status_line(self) -> str:
        alive = sum(v.alive for v in self.vehicles)
        done = sum(v.nav.complete for v in self.vehicles)
        armed = sum(v.nav.armed for v in self.vehicles if v.alive)
        obs = sum(v.stats.observations_sent for v in self.vehicles)
        line = (f"t={self.t:8.1f}s x{self.achieved_speedup(time.perf_counter() - 2.0):6.1f} "
                f"alive {alive}/{len(self.vehicles)} armed {armed} done {done} obs {obs}")
        if self.opts.signing_key is not None:
            line += f" sig-rejected {sum(v.stats.signing.rejected for v in self.vehicles)}"
        if len(self.vehicles) <= 6:  # few enough to show each: sysid:mode[*armed] item/total
            line += " | " + " ".join(v.status() for v in self.vehicles)
        return line
