"""Upload a 500-item mission over loopback UDP to a fake PX4-like vehicle (target < 1 s).

The vehicle (mavlink_bridge.testing.FakeVehicle) runs in a child process, as a real
vehicle would, bound to its own port and sending to ours (MAVLINK.md 4.1). Then, through
the fake link's UDP proxy at 20 % loss each way + 10 % duplication and reordering,
MAVSDK 4.1's MissionRaw client and ours upload the same 50-item mission over the same
seeded links (MAVLINK_BENCH_TRIALS trials each, default 5): success counts and times.
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import socket
import statistics
import time

N_ITEMS = 500
REPEATS = 5


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def _vehicle(port: int, gcs_port: int, ready: mp.synchronize.Event,
             stop: mp.synchronize.Event) -> None:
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


def _mission(n: int) -> list:
    from mission_planner.mission_items import MissionItem, renumber

    return renumber([MissionItem(i, 6, 16, 0, 1, 0.0, 2.0, 0.0, float("nan"),
                                 473977420 + 100 * i, 85455940 + 50 * (i % 20), 30.0, 0)
                     for i in range(n)])


def _measure(gcs_url: str, items: list, repeats: int) -> list[float]:
    from mavlink_bridge.connection import open_connection
    from mavlink_bridge.mission_client import MissionClient

    conn = open_connection(gcs_url, 245, 190)
    try:
        hb = conn.wait_heartbeat(5.0, system_id=1)
        if hb is None:
            raise RuntimeError("vehicle not heard")
        client = MissionClient(conn, 1, 1)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            client.upload(items)
            times.append(time.perf_counter() - t0)
        assert len(client.download()) == len(items)
        return times
    finally:
        conn.close()


def run() -> None:
    from mavlink_bridge.link import LinkConfig, UdpLinkProxy

    ctx = mp.get_context("spawn")
    port, gcs_port = _free_port(), _free_port()
    ready, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_vehicle, args=(port, gcs_port, ready, stop), daemon=True)
    proc.start()
    try:
        if not ready.wait(30):
            raise RuntimeError("vehicle process did not start")
        items = _mission(N_ITEMS)
        times = _measure(f"udpin:127.0.0.1:{gcs_port}", items, REPEATS)
        print(f"upload {N_ITEMS} items, loopback UDP: median {statistics.median(times):.3f} s, "
              f"best {min(times):.3f} s over {REPEATS} (target < 1 s)")
    finally:
        stop.set()
        proc.join(5)
    trials = int(os.environ.get("MAVLINK_BENCH_TRIALS", "5"))
    if trials > 0:
        _lossy_comparison(items[:50], trials, UdpLinkProxy, LinkConfig)


def _lossy_comparison(items: list, trials: int, proxy_cls: type, config_cls: type) -> None:
    """Vehicle -> lossy proxy -> GCS; the same seeds for MAVSDK's client and ours."""
    from mavlink_bridge.connection import open_connection
    from mavlink_bridge.mission_client import MissionClient, MissionError
    from mavlink_bridge.testing import FakeVehicle, VehicleThread

    vport, pport, gport = _free_port(), _free_port(), _free_port()
    vconn = open_connection(f"udpin:127.0.0.1:{vport}", 1, 1, clients=[("127.0.0.1", pport)])
    vehicle = FakeVehicle(vconn, heartbeat_period=0.5)

    def link(seed: int):
        cfg = config_cls(loss=0.2, dup=0.1, reorder=0.1, latency_ms=5.0, seed=seed)
        return proxy_cls(("127.0.0.1", pport), ("127.0.0.1", gport), cfg)

    results: dict[str, list[tuple[bool, float]]] = {"ours": [], "MAVSDK 4.1": []}
    with VehicleThread(vehicle):
        conn = open_connection(f"udpin:127.0.0.1:{gport}", 245, 190)
        with link(10_000):
            conn.wait_heartbeat(10.0, system_id=1)
        client = MissionClient(conn, 1, 1)
        for k in range(trials):
            vehicle.plans[0], vehicle.opaque[0], vehicle.state = [], 0, "idle"
            with link(k):
                t0 = time.perf_counter()
                try:
                    client.upload(items)
                    ok = vehicle.plans[0] == items
                except MissionError:
                    ok = False
                results["ours"].append((ok, time.perf_counter() - t0))
        conn.close()
        try:
            results["MAVSDK 4.1"] = asyncio.run(_mavsdk_trials(items, trials, gport, link,
                                                               vehicle))
        except ImportError:
            del results["MAVSDK 4.1"]
    for name, rs in results.items():
        ok_times = [t for ok, t in rs if ok]
        mean = f", mean {statistics.mean(ok_times):.1f} s" if ok_times else ""
        print(f"{name}: {sum(ok for ok, _ in rs)}/{len(rs)} uploads of {len(items)} items "
              f"succeeded at 20 % loss each way + 10 % dup/reorder{mean}")


async def _mavsdk_trials(items: list, trials: int, gport: int, link, vehicle) -> list:
    from mavsdk import ComponentType
    from mavsdk.asyncio import Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync

    plan = [MissionItem(seq=i.seq, frame=i.frame, command=i.command, current=i.current,
                        autocontinue=i.autocontinue, param1=i.param1, param2=i.param2,
                        param3=i.param3, param4=i.param4, x=i.x, y=i.y, z=i.z,
                        mission_type=i.mission_type) for i in items]
    out = []
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as gcs:
        await gcs.add_any_connection(f"udpin://127.0.0.1:{gport}")
        with link(10_000):
            system = await gcs.first_autopilot(timeout_s=10.0)
        mission = MissionRawAsync(system)
        for k in range(trials):
            vehicle.plans[0], vehicle.opaque[0], vehicle.state = [], 0, "idle"
            with link(k):
                t0 = time.perf_counter()
                try:
                    await mission.upload_mission(plan)
                    ok = vehicle.plans[0] == items
                except Exception:  # MissionRawError and friends
                    ok = False
                out.append((ok, time.perf_counter() - t0))
    return out


if __name__ == "__main__":
    run()
