"""SITL speed: 10 vehicles at >= 50x and 100 vehicles at >= 5x real time, telemetry on.

Each case builds a synthetic scenario (one UAV per row of a grid, flying east), installs a
mission per vehicle (takeoff, speed, a waypoint per cell, land) with the full PX4 onboard
telemetry (GLOBAL_POSITION_INT 50 Hz, ATTITUDE 100 Hz capped by the 50 Hz physics step,
SYS_STATUS / EXTENDED_SYS_STATE 5 Hz, HOME_POSITION 0.5 Hz, HEARTBEAT, MISSION_CURRENT),
all sent over UDP to a listening socket per vehicle that drains them, and runs for a fixed
wall time. It prints the achieved speed-up overall and for the first and second half (a
drift would show as a lower second half).
"""

from __future__ import annotations

import os
import socket
import threading
import time

from mission_planner.mission_builder import build_mission
from mission_planner.scenario import Scenario, parse_scenario
from sitl.fleet import Fleet, FleetOptions

WALL_S = float(os.environ.get("BENCH_SITL_WALL_S", "20"))
CASES = ((10, 50.0), (100, 5.0))


def scenario(n: int) -> Scenario:
    nx = 60
    uavs = [{"id": i + 1, "start": [0, i], "goal": [nx - 1, i]} for i in range(n)]
    return parse_scenario({
        "name": f"bench{n}",
        "grid": {"nx": nx, "ny": max(n, 2), "cell_size_m": 50.0, "origin_lat": 47.39,
                 "origin_lon": 8.54},
        "threat": {"n_hostile": 3, "agents": [[20, 0], [30, 1], [40, 0]]},
        "fleet": {"altitude_m": 30.0, "speed_mps": 15.0, "uav": uavs},
    }, f"bench{n}")


def _drain(socks: list[socket.socket], stop: threading.Event, count: list[int]) -> None:
    import selectors

    sel = selectors.DefaultSelector()
    for s in socks:
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
    while not stop.is_set():
        for key, _ in sel.select(0.05):
            sock = key.fileobj
            assert isinstance(sock, socket.socket)
            while True:
                try:
                    sock.recv(65535)
                    count[0] += 1
                except BlockingIOError:
                    break


def run_case(n: int, speedup: float, wall_s: float = WALL_S) -> dict[str, float]:
    sc = scenario(n)
    sinks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sinks.append(s)
    fleet = Fleet(sc, FleetOptions(speedup=speedup, local_ports=(0,) * n,
                                   remote_ports=tuple(s.getsockname()[1] for s in sinks)))
    for v in fleet.vehicles:
        u = v.uav
        path = [(x, u.start[1]) for x in range(u.start[0], u.goal[0] + 1)]
        items = build_mission(sc, u.id, path).items
        # one waypoint per cell (no path reduction) so that every cell is an item
        v.load_plan(items)
        v.arm_and_start()
    stop = threading.Event()
    count = [0]
    drain = threading.Thread(target=_drain, args=(sinks, stop, count), daemon=True)
    drain.start()
    t0 = time.perf_counter()
    fleet.run(max_wall_s=wall_s)
    t1 = time.perf_counter()
    stop.set()
    drain.join()
    mid = t0 + (t1 - t0) / 2
    samples = fleet.stats.samples
    first = [s for s in samples if s[0] <= mid]
    second = [s for s in samples if s[0] >= mid]

    def factor(ss: list[tuple[float, float]]) -> float:
        return (ss[-1][1] - ss[0][1]) / (ss[-1][0] - ss[0][0]) if len(ss) >= 2 else 0.0

    msgs = sum(v.stats.tx_messages for v in fleet.vehicles)
    fleet.close()
    for s in sinks:
        s.close()
    return {"vehicles": n, "target": speedup, "achieved": factor(samples),
            "first_half": factor(first), "second_half": factor(second),
            "sim_s": fleet.t, "wall_s": t1 - t0, "msgs_per_wall_s": msgs / (t1 - t0),
            "datagrams_received": count[0]}


def run() -> None:
    for n, speedup in CASES:
        r = run_case(n, speedup)
        ok = "OK" if r["achieved"] >= 0.98 * speedup else "BELOW TARGET"
        print(f"   {n:3d} vehicles, target {speedup:g}x: achieved {r['achieved']:.2f}x "
              f"(first half {r['first_half']:.2f}x, second half {r['second_half']:.2f}x), "
              f"{r['sim_s']:.0f} s simulated in {r['wall_s']:.1f} s, "
              f"{r['msgs_per_wall_s']:.0f} MAVLink msgs/s, "
              f"{r['datagrams_received']} datagrams drained  [{ok}]", flush=True)


if __name__ == "__main__":
    run()
