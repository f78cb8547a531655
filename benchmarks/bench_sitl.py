"""SITL speed: 10 vehicles at >= 50x and 100 vehicles at >= 5x real time, telemetry on.

Each case builds a synthetic scenario (one UAV per row of a grid, flying east), installs a
mission per vehicle (takeoff, speed, a waypoint per cell, land) with the full PX4 onboard
telemetry (GLOBAL_POSITION_INT 50 Hz, ATTITUDE 100 Hz capped by the 50 Hz physics step,
SYS_STATUS / EXTENDED_SYS_STATE 5 Hz, HOME_POSITION 0.5 Hz, HEARTBEAT, MISSION_CURRENT),
all sent over UDP to one listening socket per vehicle, drained by a separate process, and
runs for a fixed wall time. The missions zig-zag across the grid (a waypoint per cell, ~1200 s
of flight) so that every vehicle is flying for the whole run. It prints the achieved
speed-up overall and for the first and second half (a drift would show as a lower second
half), then the headroom: the factor reached when asked for as fast as possible, and the
same per CPU second of this process (what a free core would give; the machine is shared).
"""

from __future__ import annotations

import multiprocessing
import os
import socket
import time
from typing import Any

from mission_planner.mission_builder import build_mission
from mission_planner.scenario import Scenario, parse_scenario
from sitl.fleet import Fleet, FleetOptions

WALL_S = float(os.environ.get("BENCH_SITL_WALL_S", "20"))
CASES = ((10, 50.0), (100, 5.0))


def scenario(n: int) -> Scenario:
    nx = 60
    uavs = [{"id": i + 1, "start": [0, i], "goal": [1, i + 1]} for i in range(n)]
    return parse_scenario({
        "name": f"bench{n}",
        "grid": {"nx": nx, "ny": n + 1, "cell_size_m": 50.0, "origin_lat": 47.39,
                 "origin_lon": 8.54},
        "threat": {"n_hostile": 3, "agents": [[20, 0], [30, 1], [40, 0]]},
        "fleet": {"altitude_m": 30.0, "speed_mps": 15.0, "uav": uavs},
    }, f"bench{n}")


def zigzag(row: int, nx: int, legs: int = 5) -> list[tuple[int, int]]:
    """Diagonal steps between rows `row` and `row + 1`, back and forth: no two consecutive
    moves are collinear, so every cell stays a waypoint."""
    xs = list(range(nx))
    path: list[tuple[int, int]] = []
    for leg in range(legs):
        for x in (xs if leg % 2 == 0 else xs[::-1]):
            cell = (x, row + (x % 2))
            if not path or path[-1] != cell:
                path.append(cell)
    return path


def _drain(socks: list[socket.socket], stop: Any, count: Any) -> None:
    """Child process: read and discard everything the vehicles send (a GCS that keeps up)."""
    import selectors

    sel = selectors.DefaultSelector()
    for s in socks:
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
    n = 0
    while not stop.is_set():
        for key, _ in sel.select(0.05):
            sock = key.fileobj
            assert isinstance(sock, socket.socket)
            while True:
                try:
                    sock.recv(65535)
                    n += 1
                except BlockingIOError:
                    break
    count.value = n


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
        v.load_plan(build_mission(sc, v.uav.id, zigzag(v.uav.start[1], sc.grid.nx)).items)
        v.arm_and_start()
    ctx = multiprocessing.get_context("fork")
    stop = ctx.Event()
    count = ctx.Value("q", 0)
    drain = ctx.Process(target=_drain, args=(sinks, stop, count), daemon=True)
    drain.start()  # the receiving end runs in its own process, as a real GCS would
    for s in sinks:
        s.close()
    t0, c0 = time.perf_counter(), time.process_time()
    fleet.run(max_wall_s=wall_s)
    t1, c1 = time.perf_counter(), time.process_time()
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
    return {"vehicles": n, "target": speedup, "achieved": factor(samples),
            "first_half": factor(first), "second_half": factor(second),
            "sim_s": fleet.t, "wall_s": t1 - t0, "cpu_s": c1 - c0,
            "msgs_per_wall_s": msgs / (t1 - t0),
            "datagrams_received": float(count.value)}


def run() -> None:
    for n, speedup in CASES:
        r = run_case(n, speedup)
        ok = "OK" if r["achieved"] >= 0.98 * speedup else "BELOW TARGET"
        print(f"   {n:3d} vehicles, target {speedup:g}x: achieved {r['achieved']:.2f}x "
              f"(first half {r['first_half']:.2f}x, second half {r['second_half']:.2f}x), "
              f"{r['sim_s']:.0f} s simulated in {r['wall_s']:.1f} s, "
              f"{r['msgs_per_wall_s']:.0f} MAVLink msgs/s, "
              f"{r['datagrams_received']:.0f} datagrams drained  [{ok}]", flush=True)
    for n, speedup in CASES:
        r = run_case(n, 1e6, wall_s=max(WALL_S / 4, 2.0))
        per_cpu = r["sim_s"] / r["cpu_s"] if r["cpu_s"] > 0 else 0.0
        print(f"   {n:3d} vehicles, as fast as possible: {r['achieved']:.1f}x "
              f"(headroom {r['achieved'] / speedup:.2f} over the {speedup:g}x target; "
              f"first half {r['first_half']:.1f}x, second half {r['second_half']:.1f}x; "
              f"{per_cpu:.1f} simulated s per CPU s of this process, i.e. on a free core)",
              flush=True)


if __name__ == "__main__":
    run()
