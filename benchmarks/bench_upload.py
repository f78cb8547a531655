"""Upload a 500-item mission over loopback UDP to a fake PX4-like vehicle (target < 1 s).

The vehicle (mavlink_bridge.testing.FakeVehicle) runs in a child process, as a real
vehicle would, bound to its own port and sending to ours (MAVLINK.md 4.1). Also reports
the same upload through `mavplan link`'s proxy at 20 % loss each way, for comparison.
"""

from __future__ import annotations

import multiprocessing as mp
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
    # the same through the lossy proxy: vehicle -> proxy -> GCS
    port, gcs_port, proxy_port = _free_port(), _free_port(), _free_port()
    ready, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_vehicle, args=(port, proxy_port, ready, stop), daemon=True)
    proc.start()
    cfg = LinkConfig(loss=0.2, dup=0.1, reorder=0.1, latency_ms=1.0, seed=1)
    try:
        ready.wait(30)
        with UdpLinkProxy(("127.0.0.1", proxy_port), ("127.0.0.1", gcs_port), cfg):
            times = _measure(f"udpin:127.0.0.1:{gcs_port}", items[:50], 1)
        print(f"upload 50 items through the proxy at 20 % loss each way, 10 % dup/reorder: "
              f"{times[0]:.2f} s")
    finally:
        stop.set()
        proc.join(5)


if __name__ == "__main__":
    run()
