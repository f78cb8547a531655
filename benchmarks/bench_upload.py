"""Mission transfers: loss-free speed, and upload + verify through a bad link.

1. A 500-item mission over loopback UDP to a fake PX4-like vehicle in a child process
   (target < 1 s).
2. mavplan's SITL (`mavplan sitl small`, a child process) behind the lossy UDP proxy
   (mavlink_bridge.link.UdpLinkProxy) at 20 % loss + 10 % duplication + 10 % reordering
   each way, 5 ms latency: per seeded trial a 6-item mission and a 4-item fence are
   uploaded and verified by downloading both (what `mavplan upload --verify` does).
   Targets: median under 2 s, every trial succeeds (BENCH_UPLOAD_TRIALS, default 100).
   Then a 500-item mission through the same link (BENCH_UPLOAD_BIG_TRIALS, default 3;
   target under 20 s), and MAVSDK 4.1's MissionRaw client doing the same 6 + 4 upload and
   verify on the same seeds (BENCH_UPLOAD_MAVSDK_TRIALS, default 20), so that the two
   clients are measured in the same run. The 500-item case runs first with the download
   hold of the RTO alone (`MissionTiming(reorder_hold=0)`, the baseline), then as shipped,
   on the same seeds: the ratio of the medians is the number to compare across machines.
3. The same link in virtual time (the fake PX4 vehicle, mavlink_bridge.link.SimScheduler):
   6 and 500 items, upload + verify, baseline and as shipped, mean over
   BENCH_UPLOAD_VIRTUAL_SEEDS seeds (default 16): free of the machine's load.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import multiprocessing as mp
import os
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

N_ITEMS = 500
REPEATS = 5
LOSSY = {"loss": 0.2, "dup": 0.1, "reorder": 0.1, "latency_ms": 5.0}


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def _vehicle(port: int, gcs_port: int, ready: Any, stop: Any) -> None:
    from mavlink_bridge.connection import open_connection
    from mavlink_bridge.testing import FakeVehicle

    conn = open_connection(f"udpin:127.0.0.1:{port}", 1, 1, clients=[("127.0.0.1", gcs_port)])
    v = FakeVehicle(conn, capacity=1000, heartbeat_period=0.2)
    ready.set()
    while not stop.is_set():
        msg = conn.recv(0.05)
        if msg is not None:
            v.handle(msg)
        v.poll()
    conn.close()


def _mission(n: int, mission_type: int = 0) -> list:
    from mission_planner.mission_items import MissionItem, renumber

    return renumber([MissionItem(i, 6, 16 if i else 22, 0, 1, 0.0, 2.0, 0.0, math.nan,
                                 473977420 + 100 * i, 85455940 + 50 * (i % 20), 30.0,
                                 mission_type)
                     for i in range(n)])


def _fence() -> list:
    from mission_planner.mission_items import MissionItem

    return [MissionItem(i, 0, 5001, int(i == 0), 0, 4.0, 0.0, 0.0, 0.0,
                        473970000 + 3000 * (i % 2), 85450000 + 3000 * (i // 2), 0.0, 1)
            for i in range(4)]


def _loss_free() -> None:
    from mavlink_bridge.connection import open_connection
    from mavlink_bridge.mission_client import MissionClient

    ctx = mp.get_context("spawn")
    port, gcs_port = _free_port(), _free_port()
    ready, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_vehicle, args=(port, gcs_port, ready, stop), daemon=True)
    proc.start()
    try:
        if not ready.wait(30):
            raise RuntimeError("vehicle process did not start")
        items = _mission(N_ITEMS)
        conn = open_connection(f"udpin:127.0.0.1:{gcs_port}", 245, 190)
        try:
            if conn.wait_heartbeat(5.0, system_id=1) is None:
                raise RuntimeError("vehicle not heard")
            client = MissionClient(conn, 1, 1)
            times = []
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                client.upload(items)
                times.append(time.perf_counter() - t0)
            assert len(client.download()) == len(items)
        finally:
            conn.close()
        print(f"upload {N_ITEMS} items, loopback UDP, no loss: median "
              f"{statistics.median(times):.3f} s, best {min(times):.3f} s over {REPEATS} "
              f"(target < 1 s)")
    finally:
        stop.set()
        proc.join(5)


class _Sitl:
    """`mavplan sitl small` in a child process; vehicle 1 sends to `remote` (the proxy)."""

    def __init__(self) -> None:
        self.remote = _free_port()
        base = _free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mavplan", "sitl", "small", "--base-port", str(base),
             "--remote-base-port", str(self.remote), "--duration", "3600"],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if "vehicle 1" not in line:
            self.stop()
            raise RuntimeError(f"SITL did not start: {line!r}")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)


def _ours(gport: int, link: Callable[[int], Any], seeds: range, mission: list,
          fence: list, timing: Any = None) -> list[tuple[bool, float, str]]:
    from mavlink_bridge.connection import open_connection
    from mavlink_bridge.mission_client import (
        MissionClient,
        MissionError,
        MissionTiming,
        compare_plans,
    )

    out: list[tuple[bool, float, str]] = []
    conn = open_connection(f"udpin:127.0.0.1:{gport}", 245, 190)
    try:
        with link(10_000):
            if conn.wait_heartbeat(10.0, system_id=1) is None:
                raise RuntimeError("SITL vehicle 1 not heard")
        client = MissionClient(conn, 1, 1, timing or MissionTiming())
        for k in seeds:
            with link(k):
                t0 = time.perf_counter()
                why = ""
                try:
                    client.upload(mission)
                    if fence:
                        client.upload(fence)
                    diffs = compare_plans(mission, client.download(0))
                    if fence:
                        diffs += compare_plans(fence, client.download(1))
                    ok = not diffs
                    why = "; ".join(diffs[:2])
                except MissionError as exc:
                    ok, why = False, str(exc)
                out.append((ok, time.perf_counter() - t0, why))
    finally:
        conn.close()
    return out


async def _mavsdk(gport: int, link: Callable[[int], Any], seeds: range, mission: list,
                  fence: list) -> list[tuple[bool, float, str]]:
    from mavsdk import ComponentType
    from mavsdk.asyncio import Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync

    def raw(items: list) -> list:
        return [MissionItem(seq=i.seq, frame=i.frame, command=i.command, current=i.current,
                            autocontinue=i.autocontinue, param1=i.param1, param2=i.param2,
                            param3=i.param3, param4=i.param4, x=i.x, y=i.y, z=i.z,
                            mission_type=i.mission_type) for i in items]

    def same(sent: list, got: list) -> bool:
        from mavlink_bridge.mission_client import compare_plans
        from mission_planner.mission_items import MissionItem as Ours

        mine = [Ours(g.seq, g.frame, g.command, g.current, g.autocontinue, g.param1,
                     g.param2, g.param3, g.param4, g.x, g.y, g.z, g.mission_type) for g in got]
        return not compare_plans(sent, mine)

    out: list[tuple[bool, float, str]] = []
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as gcs:
        await gcs.add_any_connection(f"udpin://127.0.0.1:{gport}")
        with link(10_000):
            system = await gcs.first_autopilot(timeout_s=10.0)
        if system is None:
            raise RuntimeError("MAVSDK did not see the SITL vehicle")
        client = MissionRawAsync(system)
        for k in seeds:
            with link(k):
                t0 = time.perf_counter()
                try:
                    await client.upload_mission(raw(mission))
                    await client.upload_geofence(raw(fence))
                    ok = same(mission, await client.download_mission())
                    ok = ok and same(fence, await client.download_geofence())
                    why = "" if ok else "different plan"
                except Exception as exc:  # MissionRawError and friends
                    ok, why = False, f"{type(exc).__name__}: {str(exc).split('; params')[0]}"
                out.append((ok, time.perf_counter() - t0, why))
    return out


def _report(name: str, what: str, rs: list[tuple[bool, float, str]]) -> None:
    times = sorted(t for _, t, _ in rs)
    ok = sum(ok for ok, _, _ in rs)
    print(f"{name}: {ok}/{len(rs)} {what} succeeded; median {statistics.median(times):.2f} s, "
          f"p90 {times[int(0.9 * (len(times) - 1))]:.2f} s, max {times[-1]:.2f} s")
    for k, (good, _, why) in enumerate(rs):
        if not good:
            print(f"    seed {k}: {why}")


class _Link:
    """One lossy proxy for the whole run (as a radio link stays up); `link(seed)` gives
    both directions fresh models for that seed, so every trial sees the same packet
    fates whichever client runs it."""

    def __init__(self, listen: int, to: int) -> None:
        from mavlink_bridge.link import LinkConfig, UdpLinkProxy

        self._config = LinkConfig
        self.proxy = UdpLinkProxy(("127.0.0.1", listen), ("127.0.0.1", to),
                                  LinkConfig(seed=10_000, **LOSSY)).start()

    @contextlib.contextmanager
    def __call__(self, seed: int) -> Iterator[None]:
        from mavlink_bridge.link import LinkModel

        cfg = self._config(seed=seed, **LOSSY)
        self.proxy.forward, self.proxy.backward = LinkModel(cfg, 0), LinkModel(cfg, 1)
        yield

    def stop(self) -> None:
        self.proxy.stop()


def _lossy() -> None:
    trials = int(os.environ.get("BENCH_UPLOAD_TRIALS", "100"))
    big = int(os.environ.get("BENCH_UPLOAD_BIG_TRIALS", "3"))
    msdk = int(os.environ.get("BENCH_UPLOAD_MAVSDK_TRIALS", "20"))
    sitl = _Sitl()
    gport = _free_port()
    link = _Link(sitl.remote, gport)
    try:
        label = "20 % loss + 10 % dup + 10 % reorder each way"
        mission, fence = _mission(6), _fence()
        if trials:
            rs = _ours(gport, link, range(trials), mission, fence)
            _report("ours", f"uploads + verify of 6 mission + 4 fence items at {label} "
                            f"(target: all, median < 2 s)", rs)
        if big:
            from mavlink_bridge.mission_client import MissionTiming

            seeds = range(1000, 1000 + big)
            # baseline in the same run: the download hold of the RTO alone
            before = _ours(gport, link, seeds, _mission(N_ITEMS), [],
                           MissionTiming(reorder_hold=0.0))
            _report("ours, hold = RTO (before)", f"uploads + verify of {N_ITEMS} items at "
                                                 f"{label}", before)
            rs = _ours(gport, link, seeds, _mission(N_ITEMS), [])
            _report("ours", f"uploads + verify of {N_ITEMS} items at {label} "
                            f"(target < 20 s)", rs)
            ratio = (statistics.median(t for _, t, _ in rs)
                     / statistics.median(t for _, t, _ in before))
            print(f"    ratio of medians, ours / before: {ratio:.2f}")
        if msdk:
            try:
                rs = asyncio.run(_mavsdk(gport, link, range(msdk), mission, fence))
            except ImportError:
                print("MAVSDK not installed: no comparison")
            else:
                _report("MAVSDK 4.1", f"uploads + verify of 6 mission + 4 fence items at "
                                      f"{label}, same seeds", rs)
    finally:
        link.stop()
        sitl.stop()


def _virtual() -> None:
    """The same link in virtual time (mavlink_bridge.link.SimScheduler, the fake PX4
    vehicle of mavlink_bridge.testing): no process scheduling in the numbers, so the
    ratio of two timings is the protocol's alone. Baseline in the same run: the download
    hold of the RTO alone (reorder_hold 0)."""
    from mavlink_bridge.connection import MavConnection
    from mavlink_bridge.link import LinkConfig, sim_pair
    from mavlink_bridge.mission_client import MissionClient, MissionTiming, compare_plans
    from mavlink_bridge.testing import FakeVehicle

    seeds = range(int(os.environ.get("BENCH_UPLOAD_VIRTUAL_SEEDS", "16")))
    cfg = dict(LOSSY)
    for n in (6, N_ITEMS):
        means = {}
        for name, timing in (("before", MissionTiming(reorder_hold=0.0)),
                             ("ours", MissionTiming())):
            total, restarts = 0.0, 0
            for seed in seeds:
                sched, a, b = sim_pair(LinkConfig(seed=seed, **cfg))
                veh = FakeVehicle(MavConnection(b, 1, 1), capacity=1000)
                veh.attach_sim(b)
                client = MissionClient(MavConnection(a, 245, 190), 1, 1, timing)
                items = _mission(n)
                t0 = sched.now()
                client.upload(items)
                assert not compare_plans(items, client.download())
                total += sched.now() - t0
                restarts += client.stats.download_restarts
            means[name] = total / len(seeds)
            print(f"virtual time, {n} items upload + verify, {name}: mean {means[name]:.2f} s "
                  f"over {len(seeds)} seeds, {restarts} download restarts")
        print(f"    ratio ours / before: {means['ours'] / means['before']:.2f}")


def run() -> None:
    _loss_free()
    _virtual()
    _lossy()


if __name__ == "__main__":
    run()
