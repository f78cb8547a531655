"""The pytest fixtures' start-up: how long until the test receives a first HEARTBEAT.

Targets: one vehicle under 0.5 s, a 10-vehicle fleet under 2 s. Measured from the factory
call (`sitl.testing.start_vehicle` / `start_fleet`, what `mavplan_vehicle` and
`mavplan_fleet` call) until a HEARTBEAT from every vehicle has reached the test's own
pymavlink `udpin` connection on `fleet.url(uav)`. The first fleet of a process also starts
the forkserver (a fresh interpreter importing the simulator; the plugin starts it when
collection ends, so in a test run it overlaps the first tests): reported apart, as "cold".
Baseline in the same run: `python -m sitl` started as a subprocess (what a test did before
the plugin), until its first HEARTBEAT.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

from pymavlink import mavutil

from benchmarks.bench_sitl import scenario
from sitl.testing import SitlFleet, start_fleet, start_vehicle
from sitl.testing.ports import reserve_ports

REPEAT = int(os.environ.get("BENCH_FIXTURES_REPEAT", "10"))


def _ready(start: float, fleet: SitlFleet) -> float:
    conns = [mavutil.mavlink_connection(fleet.url(u)) for u in fleet.uav_ids]
    try:
        for c in conns:
            if c.recv_match(type="HEARTBEAT", blocking=True, timeout=30) is None:
                raise RuntimeError("no HEARTBEAT")
        return time.perf_counter() - start
    finally:
        for c in conns:
            c.close()


def _time_vehicle() -> float:
    t0 = time.perf_counter()
    with start_vehicle(home=(47.397742, 8.545594)) as v:
        return _ready(t0, v)


def _time_fleet(n: int) -> float:
    sc = scenario(n)
    t0 = time.perf_counter()
    with start_fleet(sc) as f:
        return _ready(t0, f)


def _time_cli_baseline() -> float:
    res = reserve_ports(6)
    base, remote = res.ports[0], res.ports[3]
    res.release()
    t0 = time.perf_counter()
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{remote}")
    p = subprocess.Popen([sys.executable, "-m", "sitl", "small", "--speedup", "10",
                          "--base-port", str(base), "--remote-base-port", str(remote)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        if m.recv_match(type="HEARTBEAT", blocking=True, timeout=60) is None:
            raise RuntimeError("no HEARTBEAT from python -m sitl")
        return time.perf_counter() - t0
    finally:
        m.close()
        p.terminate()
        p.wait(10)


def _row(name: str, xs: list[float], target: float | None) -> None:
    med = statistics.median(xs)
    tgt = f"  target < {target:g} s: {'met' if med < target else 'MISSED'}" if target else ""
    print(f"   {name:34s} median {med:6.3f} s  min {min(xs):6.3f}  max {max(xs):6.3f}"
          f"  (n={len(xs)}){tgt}", flush=True)


def run() -> None:
    load = os.getloadavg()[0]
    print(f"   load average {load:.1f} on {os.cpu_count()} CPUs", flush=True)
    cold = _time_vehicle()
    print(f"   cold: first vehicle of the process (starts the forkserver): {cold:.3f} s",
          flush=True)
    one = [_time_vehicle() for _ in range(REPEAT)]
    ten = [_time_fleet(10) for _ in range(max(REPEAT // 2, 3))]
    base = [_time_cli_baseline() for _ in range(3)]
    _row("1 vehicle (mavplan_vehicle)", one, 0.5)
    _row("10 vehicles (mavplan_fleet)", ten, 2.0)
    _row("baseline: python -m sitl small", base, None)
    ratio = statistics.median(base) / statistics.median(one)
    print(f"   ratio baseline / 1-vehicle fixture: {ratio:.1f}x", flush=True)
