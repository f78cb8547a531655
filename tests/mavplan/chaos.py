"""Chaos in the mission loop: the SITL and the daemons as processes on 127.0.0.1, one fault
injected while the fleet flies, and what the run lost.

Used by tests/mavplan/test_chaos.py (a short fixed-seed pass of each case) and by
benchmarks/bench_chaos.py (the long run with the issue's durations, timed). Every case
runs the agents with `--state`: an observation is *acknowledged* once its record is
fsync'd to the agent's state log (the agent acts on nothing before that,
mavplan/daemon/store.py). What a case lost is the acknowledged observations, taken just
before the fault, that some agent's state log no longer holds at the end: it must be
nothing.
"""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_bridge.connection import MavConnection
from mavlink_bridge.link import LinkConfig, UdpLinkProxy
from mavlink_bridge.observations import (
    PAYLOAD_TYPE_OBSERVATION,
    Observation,
    encode_observation,
    tunnel_payload,
)
from mavlink_bridge.signing import SigningConfig, write_key
from tests.mavplan.loop_helpers import Loop, stop

ObsKey = tuple[int, int]          # (observer, seq)
FORGED_OBSERVER = 3               # forged packets claim to come from a real agent
_POOL = 500                       # distinct forged observations, sent round and round


@dataclass
class ChaosResult:
    """Outcome of one case: the daemons' reports, the acknowledged observations before
    the fault and those of them lost, and case-specific numbers (`extra`)."""

    name: str
    uavs: list[dict[str, Any]]
    returncodes: list[int]
    acknowledged: set[ObsKey]
    lost: set[ObsKey]
    wall_s: float
    extra: dict[str, Any] = field(default_factory=dict)
    acked_when: str = "before the fault"

    @property
    def all_done(self) -> bool:
        return bool(self.uavs) and all(u["done"] and not u["lost"] for u in self.uavs)

    def summary(self) -> str:
        done = sum(bool(u["done"]) for u in self.uavs)
        extra = ", ".join(f"{k} {v}" for k, v in self.extra.items())
        return (f"{self.name}: {done}/{len(self.uavs)} arrived, {len(self.acknowledged)} "
                f"observations acknowledged {self.acked_when}, {len(self.lost)} of them lost, "
                f"{self.wall_s:.1f} s" + (f"; {extra}" if extra else ""))


# ---------------------------------------------------------------------- state logs


def state_records(state: Path, live: bool = False) -> dict[str, list[dict[str, Any]]]:
    """Every record of every agent's state log; a line that is not one whole JSON record
    raises (a half-written log).

    `live`: the agents are still writing. A reader can then see the first part of a
    record whose write is under way (a write is not atomic against a concurrent read; it
    lands a page at a time), so a last line without its newline is left out: it is not
    acknowledged yet, since the agent fsyncs a record only after writing it whole.
    """
    out: dict[str, list[dict[str, Any]]] = {}
    for p in sorted(state.glob("uav*.jsonl")):
        text = p.read_text()
        if text and not text.endswith("\n"):
            if not live:
                raise AssertionError(f"{p}: ends in half a record")
            text = text[:text.rfind("\n") + 1]
        out[p.name] = [json.loads(line) for line in text.splitlines() if line.strip()]
    return out


def observations_in(state: Path, live: bool = False) -> dict[str, set[ObsKey]]:
    return {name: {(int(r["o"]), int(r["s"])) for r in recs if r.get("r") == "obs"}
            for name, recs in state_records(state, live).items()}


def acknowledged(state: Path, live: bool = False) -> set[ObsKey]:
    """Observations durable in at least one agent's state log now."""
    if not state.exists():
        return set()
    return set().union(*observations_in(state, live).values())


def lost_of(acked: set[ObsKey], state: Path, names: list[str] | None = None,
            live: bool = False) -> set[ObsKey]:
    """Acknowledged observations missing from any agent's log (of `names`, default all)."""
    held = observations_in(state, live)
    logs = [held.get(n, set()) for n in (names or sorted(held))]
    return set().union(*(acked - h for h in logs)) if logs else set(acked)


def wait_visits(state: Path, log_name: str, n: int, timeout: float,
                fail: Callable[[str], None]) -> None:
    """Poll until `log_name` holds `n` visits (the fleet is flying)."""
    path = state / log_name
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().count('"r":"visit"') >= n:
            return
        time.sleep(0.05)
    fail(f"no {n} visits in {log_name} within {timeout:g} s")


# ---------------------------------------------------------------------- runs


def _reports(lp: Loop, names: list[str]) -> list[dict[str, Any]]:
    uavs: list[dict[str, Any]] = []
    for n in names:
        if (lp.tmp / n).exists():
            uavs += lp.report(n)["uavs"]
    return sorted(uavs, key=lambda u: int(u["id"]))


class LogWatch:
    """What each state log held at any time it was looked at: a log that later lacks an
    observation it once held lost an acknowledged one."""

    def __init__(self, state: Path) -> None:
        self.state = state
        self.seen: dict[str, set[ObsKey]] = {}

    def look(self) -> None:
        if not self.state.exists():
            return
        for name, keys in observations_in(self.state, live=True).items():
            self.seen.setdefault(name, set()).update(keys)

    def dropped(self) -> set[ObsKey]:
        now = observations_in(self.state)
        return set().union(*(k - now.get(n, set()) for n, k in self.seen.items()))


def _wait_all(procs: list[subprocess.Popen[Any]], timeout: float, lp: Loop,
              fail: Callable[[str], None], watch: LogWatch | None = None) -> list[int]:
    end = time.monotonic() + timeout
    while any(p.poll() is None for p in procs):
        if time.monotonic() > end:
            fail(f"daemon did not finish in {timeout:g} s\n{lp.logs()}")
        if watch is not None:
            watch.look()
        time.sleep(0.2)
    return [int(p.returncode) for p in procs]


def sitl_restart(lp: Loop, speedup: float, after_visits: int, down_s: float,
                 timeout: float, fail: Callable[[str], None]) -> ChaosResult:
    """The SITL process killed (SIGKILL) mid-flight and started again after `down_s`: the
    agents see their vehicles come back on the ground, upload the rest of the trip again
    and fly it."""
    state = lp.tmp / "state"
    sitl = lp.start_sitl("--speedup", str(speedup))
    t0 = time.monotonic()
    d = lp.start_daemon("--state", str(state), "--w", "0.5", "--exit-when-done")
    wait_visits(state, "uav1.jsonl", after_visits, timeout, fail)
    acked = acknowledged(state, live=True)
    stop(sitl, signal.SIGKILL)
    lp.procs.remove(sitl)
    time.sleep(down_s)   # chaos: how long the autopilot stays away (not a wait for a state)
    lp.start_sitl("--speedup", str(speedup))
    watch = LogWatch(state)
    codes = _wait_all([d], timeout, lp, fail, watch)
    uavs = _reports(lp, ["report.json"])
    return ChaosResult("sitl-restart", uavs, codes, acked,
                       lost_of(acked, state) | watch.dropped(),
                       time.monotonic() - t0,
                       {"restarts": sum(int(u.get("vehicle_restarts", 0)) for u in uavs)})


def bad_links(lp: Loop, speedup: float, loss: float, latency_ms: float, seed: int,
              timeout: float, fail: Callable[[str], None]) -> ChaosResult:
    """`loss` each way and `latency_ms` one-way on every vehicle link (the SITL's link
    emulation) and on the swarm (the daemon's)."""
    state = lp.tmp / "state"
    bad = ("--link-loss", str(loss), "--link-latency-ms", str(latency_ms), "--seed", str(seed))
    lp.start_sitl("--speedup", str(speedup), *bad)
    t0 = time.monotonic()
    d = lp.start_daemon("--state", str(state), "--w", "0.5", "--exit-when-done",
                        "--ready-timeout", "120", *bad)
    watch = LogWatch(state)
    codes = _wait_all([d], timeout, lp, fail, watch)
    uavs = _reports(lp, ["report.json"])
    # no single fault time: what any log held must still be in every log
    acked = set().union(*watch.seen.values(), acknowledged(state))
    return ChaosResult("bad-links", uavs, codes, acked,
                       lost_of(acked, state) | watch.dropped(),
                       time.monotonic() - t0,
                       {"upload_failures": sum(int(u["upload_failures"]) for u in uavs)},
                       "during the run")


class Partition:
    """Three one-agent processes whose swarm datagrams each pass a proxy per ordered pair
    (i -> j); `cut(k)` drops everything to and from agent k until `heal()`."""

    def __init__(self, lp: Loop) -> None:
        self.lp = lp
        self.binds = {u: ("127.0.0.1", lp.swarm + u - 1) for u in (1, 2, 3)}
        self.proxies: dict[tuple[int, int], UdpLinkProxy] = {}
        for i in (1, 2, 3):
            for j in (1, 2, 3):
                if i != j:
                    self.proxies[(i, j)] = UdpLinkProxy(("127.0.0.1", 0), self.binds[j],
                                                        LinkConfig()).start()

    def start_daemons(self, *extra: str) -> list[subprocess.Popen[Any]]:
        out = []
        for i in (1, 2, 3):
            peers = [a for j in (1, 2, 3) if j != i for a in (
                "--peer", "{}={}:{}".format(j, *self.proxies[(i, j)].listen_address))]
            out.append(self.lp.start_daemon(
                "--uav", str(i), "--swarm-bind", "{}:{}".format(*self.binds[i]), *peers,
                *extra, report=f"r{i}.json", log_name=f"replan{i}.log"))
        return out

    def _set(self, k: int, cfg: LinkConfig) -> None:
        for (i, j), px in self.proxies.items():
            if k in (i, j):
                px.forward.config = cfg

    def cut(self, k: int) -> None:
        self._set(k, LinkConfig(loss=1.0))

    def heal(self, k: int) -> None:
        self._set(k, LinkConfig())

    def close(self) -> None:
        for px in self.proxies.values():
            px.stop()


def partition(lp: Loop, speedup: float, after_visits: int, cut_s: float, timeout: float,
              fail: Callable[[str], None]) -> ChaosResult:
    """Agent 3 cut off from agents 1 and 2 for `cut_s` while they fly, then healed:
    `converge_s` is from the heal until every agent's log holds everything any of them
    held at the heal (`digest_periods`: the same in digest periods)."""
    from mavplan.daemon.sync import DIGEST_PERIOD_S

    state = lp.tmp / "state"
    lp.start_sitl("--speedup", str(speedup))
    part = Partition(lp)
    try:
        t0 = time.monotonic()
        daemons = part.start_daemons("--state", str(state), "--w", "0.5", "--exit-when-done")
        wait_visits(state, "uav1.jsonl", after_visits, timeout, fail)
        acked = acknowledged(state, live=True)
        part.cut(3)
        time.sleep(cut_s)   # chaos: the length of the partition
        at_heal = acknowledged(state, live=True)
        part.heal(3)
        healed = time.monotonic()
        converge_s = None
        deadline = healed + timeout
        while time.monotonic() < deadline and converge_s is None:
            if not lost_of(at_heal, state, ["uav1.jsonl", "uav2.jsonl", "uav3.jsonl"],
                       live=True):
                converge_s = time.monotonic() - healed
            else:
                time.sleep(0.02)
        if converge_s is None:
            fail(f"no convergence within {timeout:g} s of the heal\n{lp.logs()}")
        watch = LogWatch(state)
        codes = _wait_all(daemons, timeout, lp, fail, watch)
    finally:
        part.close()
    uavs = _reports(lp, ["r1.json", "r2.json", "r3.json"])
    assert converge_s is not None
    return ChaosResult("partition", uavs, codes, acked,
                       lost_of(acked, state) | watch.dropped(),
                       time.monotonic() - t0,
                       {"partition_s": cut_s, "held_at_heal": len(at_heal),
                        "converge_s": round(converge_s, 3),
                        "digest_periods": round(converge_s / DIGEST_PERIOD_S, 1)})


class Flood:
    """Forged swarm traffic at the agents' ports: unsigned observation packets, and
    packets signed with a key that is not the swarm's, `rate` of each per second at each
    port (2 x rate datagrams a second per port). `cpu_s`: the flooder's own CPU time."""

    def __init__(self, ports: list[int], rate: float, key_file: Path) -> None:
        self.ports = ports
        self.rate = rate
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        write_key(key_file)
        from mavlink_bridge.signing import load_key

        self.unsigned = _Packer(None)
        self.forged = _Packer(SigningConfig(load_key(key_file)))
        self.sent = 0
        self.cpu_s = 0.0
        self.keys: set[ObsKey] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="chaos-flood", daemon=True)

    def _run(self) -> None:
        # packed beforehand and sent in bursts every 10 ms: the flood costs the sender
        # little, the agents' ports get `rate` of each kind per second
        cpu0 = time.thread_time()
        frames = []
        for k in range(_POOL):
            obs = Observation(FORGED_OBSERVER, 1_000_000 + k, 0, (((0, 0), True),))
            self.keys.add((obs.observer, obs.seq))
            frames += [self.unsigned.frame(obs), self.forged.frame(obs)]
        addrs = [("127.0.0.1", p) for p in self.ports]
        tick = 0.01
        per_tick = max(1, round(self.rate * tick))
        k = 0
        nxt = time.monotonic()
        while not self._stop.is_set():
            for _ in range(per_tick):
                for f in (frames[2 * k], frames[2 * k + 1]):
                    for a in addrs:
                        with contextlib.suppress(OSError):
                            self.sock.sendto(f, a)
                            self.sent += 1
                k = (k + 1) % _POOL
            nxt += tick
            self.cpu_s = time.thread_time() - cpu0
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    def __enter__(self) -> Flood:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()


class _Packer:
    """Packs TUNNEL observation frames as agent FORGED_OBSERVER would (maybe signed)."""

    def __init__(self, signing: SigningConfig | None) -> None:
        self.frames: list[bytes] = []
        self.conn = MavConnection(_Sink(self.frames), system_id=FORGED_OBSERVER,
                                  component_id=191, signing=signing)

    def frame(self, obs: Observation) -> bytes:
        payload = encode_observation(obs)
        self.conn.mav.tunnel_send(0, 0, PAYLOAD_TYPE_OBSERVATION, len(payload),
                                  tunnel_payload(payload))
        return self.frames.pop()


class _Sink:
    datagram = True

    def __init__(self, out: list[bytes]) -> None:
        self.out = out

    def write(self, data: bytes) -> None:
        self.out.append(bytes(data))

    def read(self, timeout: float) -> bytes | None:
        return None

    def now(self) -> float:
        return time.monotonic()

    def close(self) -> None:
        return None


def signed_run(lp: Loop, speedup: float, flood_rate: float, timeout: float,
               fail: Callable[[str], None]) -> ChaosResult:
    """A signed fleet (vehicle links and swarm), with forged packets flooding every agent's
    swarm port at `flood_rate` per second of each kind (0: the quiet run)."""
    key = lp.tmp / "swarm.key"
    write_key(key)
    state = lp.tmp / "state"
    lp.start_sitl("--speedup", str(speedup), "--key", str(key))
    t0 = time.monotonic()
    d = lp.start_daemon("--state", str(state), "--w", "0.5", "--exit-when-done",
                        "--key", str(key))
    flood: Flood | None = None
    with contextlib.ExitStack() as stack:
        if flood_rate > 0:
            flood = stack.enter_context(Flood([lp.swarm + i for i in range(3)], flood_rate,
                                              lp.tmp / "forger.key"))
        watch = LogWatch(state)
        codes = _wait_all([d], timeout, lp, fail, watch)
    uavs = _reports(lp, ["report.json"])
    acked = set().union(*watch.seen.values(), acknowledged(state))
    extra: dict[str, Any] = {
        "flood_sent": flood.sent if flood else 0,
        "flooder_cpu_s": round(flood.cpu_s, 2) if flood else 0.0,
        "unsigned_rejected": sum(int(u["swarm_conn"]["unsigned"]) for u in uavs),
        "bad_signature_rejected": sum(int(u["swarm_conn"]["bad_signature"]) for u in uavs),
        "forged_accepted": len(acked & flood.keys) if flood else 0,
        # every replan in flight: from the observation that triggered it to the vehicle
        # holding the new mission (or to the plan, if the path did not change)
        "replan_latency_ms": sorted(r["latency_ms"] for u in uavs for r in u["replans"]),
        "replan_plan_ms": sorted(r["plan_ms"] for u in uavs for r in u["replans"]),
        "replan_upload_ms": sorted(r["upload_ms"] for u in uavs for r in u["replans"]
                                   if r["uploaded"]),
    }
    return ChaosResult("flood" if flood_rate else "quiet", uavs, codes, acked,
                       lost_of(acked, state) | watch.dropped(), time.monotonic() - t0, extra,
                       "during the run")


# ---------------------------------------------------------------------- disks


@contextlib.contextmanager
def read_only_dir(path: Path) -> Iterator[bool]:
    """`path` made read-only: chmod, and the immutable attribute where chmod does not stop
    the user (root). Yields False if it could not be made read-only here."""
    path.mkdir(parents=True, exist_ok=True)
    path.chmod(0o555)
    immutable = False
    try:
        if not _writable(path):
            yield True
            return
        immutable = subprocess.run(["chattr", "+i", str(path)], capture_output=True,
                                   check=False).returncode == 0
        yield immutable and not _writable(path)
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(path)], capture_output=True, check=False)
        path.chmod(0o755)


def _writable(path: Path) -> bool:
    probe = path / ".probe"
    try:
        probe.write_text("x")
    except OSError:
        return False
    probe.unlink()
    return True


@contextlib.contextmanager
def full_disk(path: Path, size_kb: int) -> Iterator[bool]:
    """A small tmpfs mounted at `path` (a disk that fills up); False if mounting is not
    allowed here. Unmounted on exit."""
    path.mkdir(parents=True, exist_ok=True)
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs",
                         str(path)], capture_output=True, check=False).returncode == 0
    try:
        yield ok
    finally:
        if ok:
            subprocess.run(["umount", "-l", str(path)], capture_output=True, check=False)


def full_disk_run(lp: Loop, state: Path, speedup: float, timeout: float,
                  fail: Callable[[str], None]) -> ChaosResult:
    """The fleet flies with its state directory on a disk that fills up."""
    lp.start_sitl("--speedup", str(speedup))
    t0 = time.monotonic()
    d = lp.start_daemon("--state", str(state), "--w", "0.5", "--exit-when-done")
    watch = LogWatch(state)
    codes = _wait_all([d], timeout, lp, fail, watch)
    uavs = _reports(lp, ["report.json"])
    # each agent logs on its own disk share: what its log once held it must still hold
    acked = set().union(*watch.seen.values(), acknowledged(state))
    return ChaosResult("full-disk", uavs, codes, acked, watch.dropped(),
                       time.monotonic() - t0,
                       {"state_bytes": sum(p.stat().st_size for p in state.glob("*.jsonl")),
                        "errors": sum(bool(u["error"]) for u in uavs)}, "during the run")


__all__ = ["ChaosResult", "Flood", "Partition", "acknowledged", "bad_links", "full_disk",
           "full_disk_run", "lost_of", "partition", "read_only_dir", "signed_run",
           "sitl_restart", "state_records"]
