"""Campaign throughput: `paper-table2` tasks on 1 and 2 local workers, on a Dask cluster.

Measures, on the same tasks (the first `BENCH_EXPERIMENT_SEEDS` habitats of the bundled
`paper-table2` spec, four planner modes each, default 50 -> 200 tasks):

- a plain loop of the same `simulate` calls in this process (the baseline);
- the local engine with 1 and with 2 worker processes: tasks per second, speed-up of 2
  over 1 (target >= 1.8x), and the overhead per task of 1 worker against the loop
  (target < 5%); worker start-up (spawn, imports, numba kernels from the on-disk cache)
  is timed separately, before the first task, and the rate with it is shown too;
- CPU-time accounting of each engine run, which holds on a shared machine where the wall
  times do not: the parent's CPU seconds (what it takes from the workers), the workers'
  CPU seconds per task (the same for 1 and 2 workers: no work added per worker), their
  busy fraction (inside batches over the wall time) and their share of those seconds
  spent waiting for a core (from /proc/PID/schedstat: the machine's other load);
- the machine's own ceiling: the same calls split in two halves (alternate tasks) and run
  by two bare processes at once, no engine, no pipes, no Parquet: the speed-up of that pair
  over the plain loop is the most any engine could get from two cores on this machine,
  and the engine's speed-up is reported as a fraction of it;
- a Dask scheduler and two workers started here as processes on 127.0.0.1, on the first
  `BENCH_EXPERIMENT_DASK_SEEDS` habitats (default 6 -> 24 tasks): wall time, and whether
  its Parquet content (sorted) is identical to the local engine's for those tasks.
  `BENCH_EXPERIMENT_DASK_SEEDS=0` leaves it out (the throughput part only).

Run: `python -m benchmarks experiment` (about 3-4 minutes on an idle 2-core machine; the
machine may be shared, so the numbers of one run are what they are: see
docs/benchmarks.md).
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from multiprocessing import active_children
from pathlib import Path
from typing import Any

from mavplan.experiments.engines import DaskEngine, Engine, LocalEngine, run_campaign
from mavplan.experiments.results import ResultStore, ResultWriter
from mavplan.experiments.spec import load_spec
from mavplan.experiments.tasks import Task, configure, expand, run_batch
from mission_planner.search import warm_up
from mission_planner.simulate import simulate
from mission_planner.sweep import THREADS_ENV


def _tasks(seeds: int) -> list[Task]:
    return [t for t in expand(load_spec("paper-table2")) if t.seed < seeds]


def _plain_loop(tasks: list[Task]) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of the same simulate calls in this process (its main
    thread's, from /proc as for the workers), planning on one thread as a worker does."""
    warm_up()
    saved = os.environ.get(THREADS_ENV)
    os.environ[THREADS_ENV] = "1"
    try:
        t0, c0 = time.perf_counter(), _schedstat(os.getpid())[0]
        for t in tasks:
            sc, cfg = configure(t)
            simulate(sc, cfg)
        return time.perf_counter() - t0, _schedstat(os.getpid())[0] - c0
    finally:
        if saved is None:
            os.environ.pop(THREADS_ENV, None)
        else:
            os.environ[THREADS_ENV] = saved


def _bare_half(tasks: list[Task]) -> tuple[float, float]:
    """In a bare child process: (wall, CPU) seconds of a plain loop over `tasks`."""
    return _plain_loop(tasks)


def _bare_pair(tasks: list[Task]) -> tuple[float, float]:
    """(wall seconds until both halves are done, their CPU seconds) of two bare processes
    running alternate tasks at once; the processes are started and warmed first, outside
    the time."""
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.map(_bare_half, [[], []])      # spawn, import, load the kernels
        t0 = time.perf_counter()
        halves = pool.map(_bare_half, [tasks[0::2], tasks[1::2]], chunksize=1)
        wall = time.perf_counter() - t0
    return wall, sum(cpu for _, cpu in halves)


def _parent_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)   # every thread of this process
    return ru.ru_utime + ru.ru_stime


def _schedstat(pid: int) -> tuple[float, float]:
    """(seconds on a CPU, seconds runnable but waiting for one) of a process's main
    thread, from the scheduler's own accounting."""
    try:
        with open(f"/proc/{pid}/schedstat") as fh:
            on_cpu, waiting = fh.read().split()[:2]
    except (OSError, ValueError):
        return 0.0, 0.0
    return int(on_cpu) / 1e9, int(waiting) / 1e9


@dataclass
class Run:
    """One engine run: its times and where the CPU went."""

    startup_s: float = 0.0
    wall_s: float = 0.0
    busy_s: float = 0.0            # the workers' seconds inside batches
    parent_cpu_s: float = 0.0
    worker_cpu_s: float = 0.0      # the workers' CPU seconds in the campaign
    worker_wait_s: float = 0.0     # their seconds runnable but without a core
    workers: int = 0
    pids: dict[int, tuple[float, float]] = field(default_factory=dict)


def _through(engine: Engine, tasks: list[Task], out: Path, run: Run) -> Run:
    """Run `tasks` on `engine` (results into `out`) and account for its time and CPU."""
    t0 = time.perf_counter()
    ready = engine.submit([])  # returns once a worker is up (initializer done)
    engine.result(ready)
    t1 = time.perf_counter()
    run.startup_s += t1 - t0
    run.workers = engine.workers
    local = isinstance(engine, LocalEngine)
    run.pids = {p.pid: _schedstat(p.pid) for p in active_children()
                if local and p.pid is not None}
    writer = ResultWriter(ResultStore(out))   # as `mavplan experiment` writes
    result, close = engine.result, engine.close

    def timed(fut: Any) -> tuple[list[dict[str, Any]], float]:
        rows, secs = result(fut)
        run.busy_s += secs
        return rows, secs

    def accounted(cancel: bool = False) -> None:
        for pid, (cpu0, wait0) in run.pids.items():   # before the workers exit
            cpu1, wait1 = _schedstat(pid)
            run.worker_cpu_s += cpu1 - cpu0
            run.worker_wait_s += wait1 - wait0
        close(cancel)

    engine.result = timed  # type: ignore[method-assign,assignment]
    engine.close = accounted  # type: ignore[method-assign]
    c0 = _parent_cpu()
    run_campaign(tasks, engine, lambda rows, n: writer.add(rows))
    writer.flush()
    run.wall_s = time.perf_counter() - t1
    run.parent_cpu_s = _parent_cpu() - c0
    return run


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


def _dask(tasks: list[Task], out: Path, work: Path) -> Run:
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
        return _through(engine, tasks, out, Run())
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _report(tag: str, r: Run, n: int) -> None:
    print(f"{tag}: {r.wall_s:.1f} s ({n / r.wall_s:.2f} tasks/s; with start-up "
          f"{r.startup_s:.1f} s: {n / (r.wall_s + r.startup_s):.2f} tasks/s), workers busy "
          f"{r.busy_s / r.wall_s:.2f} of {r.workers} on average", flush=True)
    line = f"   CPU: parent {r.parent_cpu_s:.2f} s ({100 * r.parent_cpu_s / r.wall_s:.1f}% of " \
           f"one core, {1000 * r.parent_cpu_s / n:.1f} ms per task)"
    if r.pids:
        waited = r.worker_wait_s / max(r.worker_cpu_s + r.worker_wait_s, 1e-9)
        line += (f"; workers {r.worker_cpu_s:.1f} s ({1000 * r.worker_cpu_s / n:.0f} ms per "
                 f"task), {100 * waited:.0f}% of their runnable time waiting for a core")
    print(line, flush=True)


def run() -> None:
    seeds = int(os.environ.get("BENCH_EXPERIMENT_SEEDS", "50"))
    dask_seeds = min(seeds, int(os.environ.get("BENCH_EXPERIMENT_DASK_SEEDS", "6")))
    tasks = _tasks(seeds)
    n = len(tasks)
    print(f"{n} paper-table2 tasks; load average at start {os.getloadavg()[0]:.1f}")
    loop_s, loop_cpu = _plain_loop(tasks)
    print(f"plain loop of simulate: {loop_s:.1f} s ({n / loop_s:.2f} tasks/s), CPU "
          f"{loop_cpu:.1f} s", flush=True)
    bare_s, bare_cpu = _bare_pair(tasks)
    print(f"two bare processes, alternate tasks, no engine: {bare_s:.1f} s "
          f"({n / bare_s:.2f} tasks/s), CPU {bare_cpu:.1f} s ({1000 * bare_cpu / n:.0f} ms per "
          f"task, {bare_cpu / loop_cpu:.3f} of the loop's): the machine's ceiling for two "
          f"cores is {loop_s / bare_s:.2f}x", flush=True)
    work = Path(tempfile.mkdtemp(prefix="bench-experiment-"))
    try:
        res: dict[int, Run] = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            engine = LocalEngine(workers)   # spawns and warms every worker
            r = Run(startup_s=time.perf_counter() - t0)
            res[workers] = _through(engine, tasks, work / f"l{workers}", r)
            _report(f"local, {workers} worker(s)", r, n)
        one, two = res[1], res[2]
        print(f"speed-up 2 workers / 1 worker: {one.wall_s / two.wall_s:.2f}x (target >= 1.8x;"
              f" with start-up {(one.wall_s + one.startup_s) / (two.wall_s + two.startup_s):.2f}x)")
        print(f"two bare processes over the plain loop, same run: {loop_s / bare_s:.2f}x; "
              f"2 workers over the loop {loop_s / two.wall_s:.2f}x = "
              f"{100 * bare_s / two.wall_s:.0f}% of that ceiling")
        print(f"overhead per task, 1 worker vs plain loop: "
              f"{100 * (one.wall_s - loop_s) / loop_s:+.1f}% "
              f"({(one.wall_s - loop_s) / n * 1000:+.0f} ms per task; target < 5%)")
        # what the CPU accounting says, whatever else runs on the machine: the work per
        # task and the parent's share do not grow with the second worker
        print(f"workers' CPU per task 2 / 1 workers: {two.worker_cpu_s / one.worker_cpu_s:.3f}; "
              f"parent CPU {one.parent_cpu_s:.2f} s / {two.parent_cpu_s:.2f} s")
        for r, tag in ((one, "1 worker"), (two, "2 workers")):
            cpu = r.worker_cpu_s + r.parent_cpu_s
            print(f"CPU overhead, {tag} (workers + parent) vs plain loop: "
                  f"{100 * (cpu - loop_cpu) / loop_cpu:+.1f}%")
        local = _canon(work / "l2")
        same1 = local == _canon(work / "l1")
        msg = f"Parquet content (sorted) identical: 1 vs 2 workers {same1}; {len(local)} rows"
        if dask_seeds > 0:
            sub = [t for t in tasks if t.seed < dask_seeds]
            d = _dask(sub, work / "dask", work)
            _report(f"dask, scheduler + 2 workers on 127.0.0.1, {len(sub)} tasks", d,
                    len(sub))
            ids = {t.id for t in sub}
            dask_rows = _canon(work / "dask")
            same = [r for r in local if r["task"] in ids] == dask_rows
            msg += f"; dask vs local {same} ({len(dask_rows)} rows)"
        print(msg)
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    run()
