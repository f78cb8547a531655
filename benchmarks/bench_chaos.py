"""Chaos in the mission loop, the long run: the cases of tests/mavplan/test_chaos.py with
real durations, timed.

Each case starts `mavplan sitl small` and `mavplan replan` (the SITL's three vehicles, one
agent each, `--state` logs) as processes on free 127.0.0.1 ports, injects its fault while
the fleet flies and reports what it lost: the observations acknowledged (fsync'd to a
state log) before the fault, or seen in a log during the run, that some log lacks at the
end. It must be nothing.

1. sitl-restart: the SITL killed with SIGKILL mid-flight, started again 5 s later; the
   agents see their vehicles back on the ground, plan and upload the rest, fly it.
2. partition: agent 3 cut off from agents 1 and 2 (three processes, the swarm through a
   proxy per pair) for 30 s while they fly (SITL in real time), then healed; the time
   from the heal until every log holds what any log held at the heal, in digest periods
   (target: a few).
3. bad-links: 50 % loss each way and 200 ms latency on every vehicle link and on the
   swarm; the fleet completes.
4. full-disk: the state directory on a 12 kB tmpfs (needs mount rights; skipped
   otherwise); the agents stop with a clear error and no half-written record.
5. flood: a signed fleet, then the same with forged packets at every agent's swarm port,
   BENCH_CHAOS_FLOOD_RATE of each kind (unsigned, signed with another key) per second
   per port, default 400: 800 datagrams of 34-47 bytes a second, about 260 kbit/s at each
   port, what an attacker filling a 250 kbit/s telemetry radio channel (the fastest SiK
   air rate) can send. Rejected and counted, forged observations accepted (must be 0),
   and the replan latency (median, p90) of the flooded run as a ratio of the quiet run
   measured in the same run (target: within 2x). Printed beside it: the CPU one forged
   datagram costs the agent (receive + reject) and the flooder (send), measured in this
   process, the flooder's CPU over the run and the fleet's (SITL + daemon) CPU per run.

Run: `python -m benchmarks chaos` (about 6-10 minutes). BENCH_CHAOS_CASES=partition,flood
picks cases by name; BENCH_CHAOS_KEEP=DIR keeps the logs and reports. Wall-clock numbers
move with the machine's load (other processes share the cores): compare the ratios.
"""

from __future__ import annotations

import os
import resource
import shutil
import socket
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tests.mavplan import chaos
from tests.mavplan.loop_helpers import Loop

CASES = ("sitl-restart", "partition", "bad-links", "full-disk", "flood")
TIMEOUT_S = 600.0
FLOOD_RATE = float(os.environ.get("BENCH_CHAOS_FLOOD_RATE", "400"))
"""Forged datagrams of each kind per second at each agent's swarm port."""


class CaseFailed(Exception):
    pass


def _fail(msg: str) -> None:
    raise CaseFailed(msg[-3000:])


def _run_case(name: str, root: Path) -> list[chaos.ChaosResult]:
    tmp = root / name
    tmp.mkdir(parents=True, exist_ok=True)
    runs: list[tuple[str, Callable[[Loop], chaos.ChaosResult]]] = []
    if name == "sitl-restart":
        runs.append(("", lambda lp: chaos.sitl_restart(lp, speedup=4, after_visits=3,
                                                         down_s=5.0, timeout=TIMEOUT_S,
                                                         fail=_fail)))
    elif name == "partition":
        runs.append(("", lambda lp: chaos.partition(lp, speedup=1, after_visits=2, cut_s=30.0,
                                                      timeout=TIMEOUT_S, fail=_fail)))
    elif name == "bad-links":
        runs.append(("", lambda lp: chaos.bad_links(lp, speedup=2, loss=0.5, latency_ms=200,
                                                      seed=11, timeout=TIMEOUT_S,
                                                      fail=_fail)))
    elif name == "full-disk":
        def full(lp: Loop) -> chaos.ChaosResult:
            state = lp.tmp / "state"
            with chaos.full_disk(state, size_kb=12) as ok:
                if not ok:
                    raise CaseFailed("skipped: cannot mount a tmpfs here")
                return chaos.full_disk_run(lp, state, speedup=4, timeout=TIMEOUT_S,
                                           fail=_fail)
        runs.append(("", full))
    elif name == "flood":
        for tag, rate in (("quiet", 0.0), ("flood", FLOOD_RATE)):
            runs.append((tag, lambda lp, rate=rate: chaos.signed_run(
                lp, speedup=4, flood_rate=rate, timeout=TIMEOUT_S, fail=_fail)))
    out = []
    for tag, fn in runs:
        d = tmp / (tag or "run")
        d.mkdir(exist_ok=True)
        lp = Loop("small", d, n=3)
        cpu0 = _children_cpu()
        try:
            r = fn(lp)
        finally:
            lp.close()
        r.extra["fleet_cpu_s"] = round(_children_cpu() - cpu0, 1)
        out.append(r)
    return out


def _children_cpu() -> float:
    """CPU seconds of the child processes waited for so far (the SITL and the daemon)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _flood_cost(n: int = 4000) -> str:
    """CPU per forged datagram: sending it, and receiving + rejecting it at a signed
    agent's swarm transport (SwarmTransport + MavConnection, as in the daemon)."""
    from mavlink_bridge.connection import MavConnection
    from mavlink_bridge.observations import Observation
    from mavlink_bridge.signing import SigningConfig, load_key
    from mavplan.daemon.swarm import SwarmTransport

    d = Path(tempfile.mkdtemp(prefix="bench-flood-cost-"))
    try:
        chaos.write_key(d / "swarm.key")
        chaos.write_key(d / "forger.key")
        packers = (chaos._Packer(None),
                   chaos._Packer(SigningConfig(load_key(d / "forger.key"))))
        frames = [p.frame(Observation(chaos.FORGED_OBSERVER, 1_000_000 + k, 0,
                                      (((0, 0), True),)))
                  for k in range(250) for p in packers]
        rx = SwarmTransport(("127.0.0.1", 0), [])
        port = int(rx.sock.getsockname()[1])
        conn = MavConnection(rx, system_id=1, component_id=191,
                             signing=SigningConfig(load_key(d / "swarm.key")))
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            t0 = time.process_time()
            for i in range(n):
                tx.sendto(frames[i % len(frames)], ("127.0.0.1", port))
            send_us = (time.process_time() - t0) / n * 1e6
            t0 = time.process_time()
            idle = 0
            while idle < 3:
                before = rx.stats.received_packets
                conn.recv(0.0)
                idle = idle + 1 if rx.stats.received_packets == before else 0
            got = rx.stats.received_packets
            recv_us = (time.process_time() - t0) / max(1, got) * 1e6
            rejected = conn.stats.unsigned + conn.stats.bad_signature
        finally:
            tx.close()
            rx.sock.close()
        per_s = 2 * FLOOD_RATE * 3
        return (f"a forged datagram costs the agent {recv_us:.1f} us of CPU (receive + reject, "
                f"{rejected} of {got} rejected) and the flooder {send_us:.1f} us (send); at "
                f"{per_s:.0f} datagrams/s (3 ports) that is {per_s * recv_us / 1e4:.1f} % and "
                f"{per_s * send_us / 1e4:.1f} % of one core")
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _latency(r: chaos.ChaosResult, key: str = "replan_latency_ms") -> tuple[float, float]:
    xs: list[float] = r.extra.get(key, [])
    if not xs:
        return float("nan"), float("nan")
    return statistics.median(xs), xs[min(len(xs) - 1, int(0.9 * len(xs)))]


def run() -> None:
    picked = [c for c in os.environ.get("BENCH_CHAOS_CASES", ",".join(CASES)).split(",") if c]
    keep = os.environ.get("BENCH_CHAOS_KEEP")
    root = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="bench-chaos-"))
    try:
        print(f"load average at start: {os.getloadavg()[0]:.1f} (2 cores shared with other "
              "work: wall-clock numbers vary with it)", flush=True)
        for name in picked:
            if name not in CASES:
                print(f"{name}: unknown case (cases: {', '.join(CASES)})", flush=True)
                continue
            try:
                results = _run_case(name, root)
            except CaseFailed as exc:
                print(f"{name}: FAILED: {exc}", flush=True)
                continue
            for r in results:
                shown = {k: v for k, v in r.extra.items() if not k.startswith("replan_")}
                line = chaos.ChaosResult(r.name, r.uavs, r.returncodes, r.acknowledged,
                                         r.lost, r.wall_s, shown, r.acked_when).summary()
                print(f"  {line}", flush=True)
            if name == "flood" and len(results) == 2:
                (qm, q90), (fm, f90) = _latency(results[0]), _latency(results[1])
                print(f"  flood rate {FLOOD_RATE:g} of each kind per second per port "
                      f"({2 * FLOOD_RATE:g} datagrams/s at each of 3 agents); "
                      f"{_flood_cost()}", flush=True)
                print(f"  replan latency quiet median {qm:.1f} ms p90 {q90:.1f} ms, flooded "
                      f"median {fm:.1f} ms p90 {f90:.1f} ms: ratio {fm / qm:.2f} (median), "
                      f"{f90 / q90:.2f} (p90); target <= 2; load average now "
                      f"{os.getloadavg()[0]:.1f}", flush=True)
                for r in results:
                    (pm, p90), (um, u90) = (_latency(r, "replan_plan_ms"),
                                            _latency(r, "replan_upload_ms"))
                    print(f"    {r.name}: {len(r.extra['replan_latency_ms'])} replans; planning "
                          f"median {pm:.1f} ms p90 {p90:.1f} ms; upload median {um:.1f} ms "
                          f"p90 {u90:.1f} ms", flush=True)
    finally:
        if not keep:
            shutil.rmtree(root, ignore_errors=True)


def _main(argv: list[str]) -> Any:
    if argv:
        os.environ["BENCH_CHAOS_CASES"] = ",".join(argv)
    run()


if __name__ == "__main__":
    import sys

    _main(sys.argv[1:])
