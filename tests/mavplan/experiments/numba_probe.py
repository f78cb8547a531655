"""Run in a campaign's worker process: the tasks of a batch, and what numba did there.

Each call returns the worker's pid, how many tasks this process has run so far, every
numba kernel of mission_planner with how many times each of its signatures was loaded
from the on-disk cache or compiled (since the process started: the engine's warm-up
included), and how many compilations happened during this batch's tasks.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from numba.core import event
from numba.core.dispatcher import Dispatcher

from mavplan.experiments.tasks import Task, run_batch

_tasks_run = 0
_compiles: list[str] = []


class _Listener(event.Listener):
    def on_start(self, ev: event.Event) -> None:
        _compiles.append(ev.data["dispatcher"].py_func.__qualname__)

    def on_end(self, ev: event.Event) -> None:
        pass


_LISTENER = _Listener()
event.register("numba:compile", _LISTENER)


def _kernel_loads() -> dict[str, list[int]]:
    """kernel name -> load/compile count of each signature it has."""
    out: dict[str, list[int]] = {}
    for name, mod in list(sys.modules.items()):
        if not name.startswith("mission_planner"):
            continue
        for attr, obj in vars(mod).items():
            if isinstance(obj, Dispatcher):
                st = obj.stats
                counts = st.cache_hits + st.cache_misses
                out[f"{name}.{attr}"] = [counts[s] for s in counts]
    return out


def probe_batch(tasks: list[Task]) -> dict[str, Any]:
    global _tasks_run
    before = len(_compiles)
    rows, _ = run_batch(tasks)
    _tasks_run += len(tasks)
    return {"pid": os.getpid(), "tasks_run": _tasks_run, "rows": len(rows),
            "loads": _kernel_loads(), "compiled_in_tasks": _compiles[before:]}
