"""Campaign throughput: `paper-table2` tasks on 1 and 2 local workers, on a Dask cluster.

Measures, on the same tasks (the first `BENCH_EXPERIMENT_SEEDS` habitats of the bundled
`paper-table2` spec, four planner modes each, default 6 -> 24 tasks):

- a plain loop of the same `simulate` calls in this process (the baseline);
- the local engine with 1 and with 2 worker processes: tasks per second, speed-up of 2
  over 1 (target >= 1.8x), and the overhead per task of 1 worker against the loop
  (target < 5%); worker start-up (spawn, imports, numba kernels from the on-disk cache)
  is timed separately, before the first task;
- a Dask scheduler and two workers started here as processes on 127.0.0.1: wall time,
  and whether its Parquet content (sorted) is identical to the local engine's.

Run: `python -m benchmarks experiment` (a few minutes; the machine may be shared, so
the numbers of one run are what they are: see docs/benchmarks.md).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mavplan.experiments.engines import DaskEngine, Engine, LocalEngine, run_campaign
from mavplan.experiments.results import ResultStore
from mavplan.experiments.spec import load_spec
from mavplan.experiments.tasks import Task, configure, expand, run_batch
from mission_planner.search import warm_up
from mission_planner.simulate import simulate


def _tasks() -> list[Task]:
    seeds = int(os.environ.get("BENCH_EXPERIMENT_SEEDS", "6"))
    return [t for t in expand(load_spec("paper-table2")) if t.seed < seeds]


def _plain_loop(tasks: list[Task]) -> float:
    warm_up()
    t0 = time.perf_counter()
    for t in tasks:
        sc, cfg = configure(t)
        simulate(sc, cfg)
    return time.perf_counter() - t0


BUSY: dict[str, float] = {}


def _through(engine: Engine, tasks: list[Task], out: Path, tag: str) -> tuple[float, float]:
    """(start-up seconds, campaign seconds) on an engine, results into `out`.

    BUSY[tag] gets the seconds the workers spent inside their batches: over the wall
    time, how many workers were computing on average (2.0 = both all the time)."""
    t0 = time.perf_counter()
    ready = engine.submit([])  # returns once a worker is up (initializer done)
    engine.result(ready)
    t1 = time.perf_counter()
    store = ResultStore(out)
    busy = 0.0
    result = engine.result

    def timed(fut: object) -> tuple[list[dict[str, object]], float]:
        nonlocal busy
        rows, secs = result(fut)
        busy += secs
        return rows, secs

    engine.result = timed  # type: ignore[method-assign]
    run_campaign(tasks, engine, lambda rows, n: store.append(rows))
    BUSY[tag] = busy
    return t1 - t0, time.perf_counter() - t1


def _canon(out: Path) -> list[dict[str, object]]:
    """Rows sorted by (task, uav), NaN (w of a bound run, bound of a fixed-w run) as None:
    arrow's equality never finds NaN equal to NaN."""
    rows = ResultStore(out).read().to_pylist()
    return [{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()}
            for r in rows]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask(tasks: list[Task], out: Path, work: Path) -> tuple[float, float]:
    from distributed import Client

    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], cwd=work, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-nanny",
                 "--no-dashboard", "--host", "127.0.0.1"], cwd=work,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 180
        while True:
            try:
                with Client(address, timeout=5) as c:
                    c.wait_for_workers(2, timeout=max(1.0, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        # the workers load the kernels on their first task; warm them like the local pool
        engine = DaskEngine(address)
        futs = [engine.client.submit(run_batch, [], pure=False) for _ in range(4)]
        engine.client.gather(futs)
        return _through(engine, tasks, out, "dask")
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def run() -> None:
    tasks = _tasks()
    n = len(tasks)
    print(f"{n} paper-table2 tasks; load average at start {os.getloadavg()[0]:.1f}")
    loop_s = _plain_loop(tasks)
    print(f"plain loop of simulate: {loop_s:.1f} s ({n / loop_s:.2f} tasks/s)")
    work = Path(tempfile.mkdtemp(prefix="bench-experiment-"))
    try:
        res: dict[str, tuple[float, float]] = {}
        for workers in (1, 2):
            tag = f"local{workers}"
            t0 = time.perf_counter()
            engine = LocalEngine(workers)   # spawns and warms every worker
            spawn_s = time.perf_counter() - t0
            up, wall = _through(engine, tasks, work / f"l{workers}", tag)
            res[tag] = (up + spawn_s, wall)
            up += spawn_s
            print(f"local, {workers} worker(s): {wall:.1f} s ({n / wall:.2f} tasks/s), "
                  f"start-up {up:.1f} s, workers busy {BUSY[tag] / wall:.2f} on average",
                  flush=True)
        res["dask"] = _dask(tasks, work / "dask", work)
        up, wall = res["dask"]
        print(f"dask, scheduler + 2 workers on 127.0.0.1: {wall:.1f} s ({n / wall:.2f} "
              f"tasks/s), connect + warm-up {up:.1f} s, workers busy "
              f"{BUSY['dask'] / wall:.2f} on average")
        one, two = res["local1"][1], res["local2"][1]
        print(f"speed-up 2 workers / 1 worker: {one / two:.2f}x (target >= 1.8x)")
        print(f"overhead per task, 1 worker vs plain loop: {100 * (one - loop_s) / loop_s:+.1f}% "
              f"({(one - loop_s) / n * 1000:+.0f} ms per task; target < 5%)")
        local = _canon(work / "l2")
        same = local == _canon(work / "dask")
        same1 = local == _canon(work / "l1")
        print(f"Parquet content (sorted) identical: dask vs local {same}, "
              f"1 vs 2 workers {same1}; {len(local)} rows")
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    run()
