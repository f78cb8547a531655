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
   clients are measured in the same run. The 500-item case runs first with the previous
   client timing (`BEFORE`: 30 ms RTO floor, backoff from the second timeout in a row, the
   baseline), then as shipped, on the same seeds: the ratio of the medians is the number
   to compare across machines. Each 500-item trial prints where its time went (upload /
   download, client timeouts and the time waited on them, download holds, restarts).
3. The same link in virtual time (mavlink_bridge.link.SimScheduler, the SITL's mission
   server `sitl.mission_server.MissionServer` ticked every 20 ms as in the SITL): 6 and
   500 items, upload + verify, mean over BENCH_UPLOAD_VIRTUAL_SEEDS seeds (default 16),
   for the previous client against PX4's fixed 250 ms re-request timer, the shipped
   client against that timer, and the shipped client against the SITL's adaptive timer:
   free of the machine's load, with the exchanges, timeouts and restarts counted.

4. The lossy part's shape in virtual time (`virtual-run`): 6 + 4 items upload + verify,
   one client across BENCH_UPLOAD_VIRTUAL_RUN_SEEDS seeds (default 100), so that late
   copies of one trial's packets reach the next, as through the real proxy.

BENCH_UPLOAD_PARTS=loss-free,virtual,virtual-run,lossy (default: all four) picks the parts;
BENCH_UPLOAD_DETAIL=1 prints where each 6 + 4 trial's time went, as for the 500 items.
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
from dataclasses import replace
from typing import Any

N_ITEMS = 500
REPEATS = 5
LOSSY = {"loss": 0.2, "dup": 0.1, "reorder": 0.1, "latency_ms": 5.0}
BEFORE = {"min_timeout": 0.03, "free_timeouts": 1}
"""MissionTiming of the previous client: the baseline measured in the same run."""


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


def _split(stats: Any, before: Any) -> str:
    """What one trial's transfers cost, from the client's TransferStats (after - before)."""
    d = {k: getattr(stats, k) - getattr(before, k) for k in vars(stats)}
    return (f"{d['resends']} timeouts waiting {d['waited_s']:.2f} s, {d['holds']} holds "
            f"{d['hold_s']:.2f} s, restarts {d['upload_restarts']} up / "
            f"{d['download_restarts']} down")


def _ours(gport: int, link: Callable[[int], Any], seeds: range, mission: list,
          fence: list, timing: Any = None,
          detail: bool = False) -> list[tuple[bool, float, str]]:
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
                at_start = replace(client.stats)
                try:
                    client.upload(mission)
                    if fence:
                        client.upload(fence)
                    t_up = time.perf_counter() - t0
                    at_up = replace(client.stats)
                    diffs = compare_plans(mission, client.download(0))
                    if fence:
                        diffs += compare_plans(fence, client.download(1))
                    if detail:
                        print(f"    seed {k}: upload {t_up:.2f} s ({_split(at_up, at_start)}); "
                              f"download {time.perf_counter() - t0 - t_up:.2f} s "
                              f"({_split(client.stats, at_up)})", flush=True)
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
            rs = _ours(gport, link, range(trials), mission, fence,
                       detail=os.environ.get("BENCH_UPLOAD_DETAIL", "") == "1")
            _report("ours", f"uploads + verify of 6 mission + 4 fence items at {label} "
                            f"(target: all, median < 2 s)", rs)
        if big:
            from mavlink_bridge.mission_client import MissionTiming

            seeds = range(1000, 1000 + big)
            # baseline in the same run: the previous client timing
            before = _ours(gport, link, seeds, _mission(N_ITEMS), [], MissionTiming(**BEFORE),
                           detail=True)
            _report("ours, previous timing (before)", f"uploads + verify of {N_ITEMS} items "
                                                      f"at {label}", before)
            rs = _ours(gport, link, seeds, _mission(N_ITEMS), [], detail=True)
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
    """The same link in virtual time (mavlink_bridge.link.SimScheduler, the SITL's mission
    server ticked every 20 ms as in the SITL): no process scheduling in the numbers, so
    the ratio of two timings is the protocol's alone. Baseline in the same run: the
    previous client against PX4's fixed re-request timer."""
    from mavlink_bridge.connection import MavConnection
    from mavlink_bridge.link import LinkConfig, sim_pair
    from mavlink_bridge.mission_client import MissionClient, MissionTiming, compare_plans
    from sitl.mission_server import MissionServer

    seeds = range(int(os.environ.get("BENCH_UPLOAD_VIRTUAL_SEEDS", "16")))
    combos = (("before: previous client, PX4 250 ms timer", MissionTiming(**BEFORE), False),
              ("ours, PX4 250 ms timer", MissionTiming(), False),
              ("ours, SITL adaptive timer", MissionTiming(), True))
    for n in (6, N_ITEMS):
        means = {}
        for name, timing, adaptive in combos:
            up = down = 0.0
            tot: dict[str, float] = {}
            for seed in seeds:
                sched, a, b = sim_pair(LinkConfig(seed=seed, **LOSSY))
                vconn = MavConnection(b, 1, 1)
                server = MissionServer(1, 1, vconn.send, adaptive_retry=adaptive)
                b.on_receive = lambda d, v=vconn, s=server, c=sched: [
                    s.handle(m, c.now()) for m in v.feed(d)]
                sched.every(0.02, lambda s=server, c=sched: s.tick(c.now()))
                client = MissionClient(MavConnection(a, 245, 190), 1, 1, timing)
                items = _mission(n)
                t0 = sched.now()
                client.upload(items)
                t1 = sched.now()
                mid = replace(client.stats)
                assert not compare_plans(items, client.download())
                up += t1 - t0
                down += sched.now() - t1
                for k, v in (("up timeouts", mid.resends), ("up waited", mid.waited_s),
                             ("vehicle re-requests", server.stats.requests_resent),
                             ("down timeouts", client.stats.resends - mid.resends),
                             ("down waited", client.stats.waited_s - mid.waited_s),
                             ("holds", client.stats.holds), ("held", client.stats.hold_s),
                             ("restarts", client.stats.download_restarts
                              + client.stats.upload_restarts)):
                    tot[k] = tot.get(k, 0.0) + v
            k_ = len(seeds)
            means[name] = (up + down) / k_
            m = {k: v / k_ for k, v in tot.items()}
            print(f"virtual time, {n} items, {name}: upload {up / k_:.2f} s + verify "
                  f"{down / k_:.2f} s = {means[name]:.2f} s (mean of {k_} seeds)\n"
                  f"    upload: {n} exchanges, {m['up timeouts']:.0f} client timeouts waiting "
                  f"{m['up waited']:.2f} s, {m['vehicle re-requests']:.0f} vehicle re-requests;"
                  f" download: {n + 1} exchanges, {m['down timeouts']:.0f} timeouts waiting "
                  f"{m['down waited']:.2f} s, {m['holds']:.0f} holds {m['held']:.2f} s; "
                  f"{m['restarts']:.2f} restarts", flush=True)
        first = combos[0][0]
        for name, _, _ in combos[1:]:
            print(f"    ratio {name} / before: {means[name] / means[first]:.2f}")


def _virtual_run() -> None:
    """The real-time part's shape in virtual time: 6 + 4 items uploaded and verified per
    seed by one client kept across BENCH_UPLOAD_VIRTUAL_RUN_SEEDS seeds (default 100), the
    SITL's adaptive server, the link reseeded per trial. Late copies of one trial's
    packets reach the next one, as through the real proxy."""
    from mavlink_bridge.connection import MavConnection
    from mavlink_bridge.link import LinkConfig, LinkModel, sim_pair
    from mavlink_bridge.mission_client import (
        MissionClient,
        MissionError,
        MissionTiming,
        compare_plans,
    )
    from sitl.mission_server import MissionServer

    n = int(os.environ.get("BENCH_UPLOAD_VIRTUAL_RUN_SEEDS", "100"))
    sched, a, b = sim_pair(LinkConfig(seed=10_000, **LOSSY))
    vconn = MavConnection(b, 1, 1)
    server = MissionServer(1, 1, vconn.send, adaptive_retry=True)
    b.on_receive = lambda d: [server.handle(m, sched.now()) for m in vconn.feed(d)]
    sched.every(0.02, lambda: server.tick(sched.now()))
    client = MissionClient(MavConnection(a, 245, 190), 1, 1, MissionTiming())
    mission, fence = _mission(6), _fence()
    times, failed = [], 0
    for seed in range(n):
        cfg = LinkConfig(seed=seed, **LOSSY)
        a.model, b.model = LinkModel(cfg, 0), LinkModel(cfg, 1)
        t0 = sched.now()
        try:
            client.upload(mission)
            client.upload(fence)
            failed += bool(compare_plans(mission, client.download(0))
                           + compare_plans(fence, client.download(1)))
        except MissionError:
            failed += 1
        times.append(sched.now() - t0)
    ts = sorted(times)
    st = client.stats
    print(f"virtual time, 6 + 4 items upload + verify, one client for {n} seeds: "
          f"{n - failed}/{n} succeeded; median {statistics.median(ts):.2f} s, mean "
          f"{statistics.mean(ts):.2f} s, p90 {ts[int(0.9 * (n - 1))]:.2f} s, max {ts[-1]:.2f} s;"
          f" restarts {st.upload_restarts} up / {st.download_restarts} down", flush=True)


def _parts() -> list[str]:
    return [p for p in os.environ.get("BENCH_UPLOAD_PARTS",
                                      "loss-free,virtual,virtual-run,lossy")
            .split(",") if p]


def run() -> None:
    parts = _parts()
    for name, fn in (("loss-free", _loss_free), ("virtual", _virtual),
                     ("virtual-run", _virtual_run), ("lossy", _lossy)):
        if name in parts:
            fn()


if __name__ == "__main__":
    run()
