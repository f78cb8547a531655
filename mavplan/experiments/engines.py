"""Where tasks run: local worker processes (the default), or an existing Dask cluster.

Both engines take batches of tasks and give back their rows; `run_campaign` sizes the
batches so that each takes at least `MIN_BATCH_S` (measured on the batches done so far),
keeps every worker busy with two batches in flight, and hands each finished batch to
the caller at once. Workers live for the whole campaign, so the numba kernels are loaded
once per worker. The last `TAIL_FRACTION` of the tasks go longest first (by the mean
time of the tasks of the same kind done so far: same scenario source and factor levels,
any seed), so that the workers finish together rather than one waiting on the other's
last long task; before that the tasks keep their order (id order from the campaign), so
that the progress line's rate is that of the whole mix.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import re
import signal
import threading
from collections import deque
from collections.abc import Callable, Hashable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, Protocol

from mavplan.experiments.tasks import Task, run_batch
from mission_planner.errors import InputError

__all__ = ["DaskEngine", "Engine", "LocalEngine", "check_scheduler_address", "run_campaign"]

log = logging.getLogger(__name__)

MIN_BATCH_S = 0.1
MAX_BATCH = 256
TAIL_FRACTION = 0.25
POLL_S = 0.25  # the longest a wait for a batch lasts before a Ctrl-C is looked at
SCHEDULER_RE = re.compile(r"^(tcp|tls|inproc|ucx)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-_]+):(\d+)$")

Rows = list[dict[str, Any]]


class Engine(Protocol):
    workers: int

    def submit(self, batch: list[Task]) -> Any: ...

    def wait_any(self, futures: set[Any]) -> tuple[set[Any], set[Any]]: ...

    def result(self, future: Any) -> tuple[Rows, float]: ...

    def close(self, cancel: bool = False) -> None: ...


def _init_worker() -> None:
    """Ctrl-C is the parent's to handle; plan on one thread (the campaign's parallelism is
    its worker processes: `--workers N` uses N cores, and threads on top of them would
    only contend); load the search kernels once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from mission_planner.sweep import THREADS_ENV

    os.environ[THREADS_ENV] = "1"
    from mission_planner.search import warm_up

    warm_up()


class LocalEngine:
    """Worker processes on this machine (spawned, so no lock is inherited mid-use)."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        ctx = multiprocessing.get_context("spawn")
        self.pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker)
        # the pool spawns a worker only when none is idle: start them all now, together,
        # rather than one late in the campaign
        wait([self.pool.submit(run_batch, []) for _ in range(self.workers)])

    def submit(self, batch: list[Task]) -> Future[tuple[Rows, float]]:
        return self.pool.submit(run_batch, batch)

    def wait_any(self, futures: set[Any]) -> tuple[set[Any], set[Any]]:
        """The futures done within POLL_S (maybe none) and the others."""
        done, pending = wait(futures, timeout=POLL_S, return_when=FIRST_COMPLETED)
        return set(done), set(pending)

    def result(self, future: Any) -> tuple[Rows, float]:
        rows, secs = future.result()
        return rows, secs

    def close(self, cancel: bool = False) -> None:
        if cancel:
            self.pool.shutdown(wait=False, cancel_futures=True)
            # the pool's own workers (children of this process), by PID
            for p in multiprocessing.active_children():
                p.terminate()
            for p in multiprocessing.active_children():
                p.join(timeout=5)
        else:
            self.pool.shutdown(wait=True)


def check_scheduler_address(address: str) -> str:
    """`tcp://HOST:PORT` (also tls://, ucx://, inproc://); raises InputError naming the flag."""
    m = SCHEDULER_RE.match(address.strip())
    if not m or not 0 < int(m.group(3)) < 65536:
        raise InputError(f"--scheduler: expected tcp://HOST:PORT, got {address!r}")
    return address.strip()


class DaskEngine:
    """An existing Dask distributed cluster (`dask scheduler` / `dask worker`)."""

    def __init__(self, address: str, timeout_s: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - a declared dependency
            raise InputError(f"--scheduler: dask distributed is not installed ({exc}); "
                             "pip install 'dask[distributed]'") from None
        address = check_scheduler_address(address)
        try:
            self.client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler: cannot reach {address}: {exc}") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def submit(self, batch: list[Task]) -> Any:
        return self.client.submit(run_batch, batch, pure=False)

    def wait_any(self, futures: set[Any]) -> tuple[set[Any], set[Any]]:
        """The futures done within POLL_S (maybe none) and the others: a Ctrl-C is looked
        at between two waits, so a wait must not last as long as a batch can."""
        from distributed import wait as dask_wait

        try:
            res = dask_wait(list(futures), timeout=POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return set(), set(futures)
        return set(res.done), set(res.not_done)

    def result(self, future: Any) -> tuple[Rows, float]:
        rows, secs = future.result()
        return rows, secs

    def close(self, cancel: bool = False) -> None:
        """Closing the client releases every batch it submitted, so a campaign stopped
        early (`cancel`) leaves nothing queued on the cluster: the scheduler drops the
        batches not started (one already running finishes, its rows unused)."""
        self.client.close()


@contextmanager
def _ctrl_c_between_waits() -> Iterator[threading.Event]:
    """Ctrl-C (SIGINT) sets the event instead of raising wherever the main thread is:
    raised inside the process pool's own code (a submit, a wait), KeyboardInterrupt can
    leave the pool half-updated, and the campaign then neither stops nor finishes. The
    loop raises it itself between two waits. Left alone when SIGINT is not Python's
    default handler (another handler, or ignored) or off the main thread."""
    stop = threading.Event()
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield stop
        return
    signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def run_campaign(tasks: list[Task], engine: Engine,
                 on_batch: Callable[[Rows, int], None]) -> int:
    """Run every task; `on_batch(rows, n_tasks)` gets each finished batch.

    Returns
    -------
    int
        the number of tasks run. On KeyboardInterrupt (or a task that fails) the engine
        is stopped (what finished has already been handed over) and the error propagates.
    """
    identities: dict[int, str] = {}   # ScenarioSource.identity() of each source, once

    def kind(task: Task) -> Hashable:
        """Tasks that cost about the same: one scenario source and levels, any seed."""
        key = id(task.source)
        if key not in identities:
            identities[key] = task.source.identity()
        return (identities[key], task.levels)

    queue: deque[tuple[Hashable, Task]] = deque((kind(t), t) for t in tasks)
    tail = max(4 * engine.workers, math.ceil(TAIL_FRACTION * len(tasks)))
    inflight: dict[Any, list[Hashable]] = {}
    cost: dict[Hashable, list[float]] = {}    # kind -> [seconds, tasks] done so far
    spent_s, spent_tasks = 0.0, 0
    done = 0
    sorted_at = -1   # spent_tasks when the tail was last put longest first

    def next_size() -> int:
        if spent_tasks == 0:
            return 1
        per_task = spent_s / spent_tasks
        size = math.ceil(MIN_BATCH_S / per_task) if per_task > 0 else MAX_BATCH
        # keep about four batches per worker left, so the last ones balance
        share = max(1, len(queue) // (4 * engine.workers))
        return max(1, min(size, share, MAX_BATCH))

    def longest_first() -> None:
        nonlocal queue, sorted_at
        means = {k: s / n for k, (s, n) in cost.items()}
        unknown = max(means.values(), default=0.0)   # not seen yet: run it early
        queue = deque(sorted(queue, key=lambda kt: -means.get(kt[0], unknown)))
        sorted_at = spent_tasks

    with _ctrl_c_between_waits() as stop:
        try:
            while queue or inflight:
                if stop.is_set():
                    raise KeyboardInterrupt
                while queue and len(inflight) < 2 * engine.workers:
                    # sorted again as the means firm up, a few times (a sort is O(n log n))
                    if len(queue) <= tail and cost and (sorted_at < 0
                                                        or spent_tasks > 1.1 * sorted_at):
                        longest_first()
                    n = next_size()
                    batch = [queue.popleft() for _ in range(min(n, len(queue)))]
                    inflight[engine.submit([t for _, t in batch])] = [k for k, _ in batch]
                finished, _ = engine.wait_any(set(inflight))
                for fut in finished:
                    kinds = inflight.pop(fut)
                    rows, secs = engine.result(fut)
                    for k in kinds:
                        c = cost.setdefault(k, [0.0, 0])
                        c[0] += secs / len(kinds)
                        c[1] += 1
                    spent_s += secs
                    spent_tasks += len(kinds)
                    done += len(kinds)
                    on_batch(rows, len(kinds))
        except BaseException:  # Ctrl-C or a failed task: stop the workers, keep what is written
            engine.close(cancel=True)
            raise
    engine.close()
    return done
