"""The numba kernels are loaded (or compiled) once per worker process, not per task."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from mavplan.experiments.engines import LocalEngine
from mavplan.experiments.spec import load_spec
from mavplan.experiments.tasks import expand
from tests.mavplan.experiments.helpers import write_spec
from tests.mavplan.experiments.numba_probe import probe_batch


@pytest.mark.slow
def test_each_worker_loads_every_kernel_once_across_many_tasks(tmp_path: Path) -> None:
    spec = write_spec(tmp_path, seeds=3, factors='comm_range_m = [0.0, "inf"]')
    tasks = expand(load_spec(str(spec)))
    assert len(tasks) == 18
    engine = LocalEngine(2)   # warms every worker (the engine's initializer)
    try:
        # what the warm-up loaded, before any task
        first = [engine.pool.submit(probe_batch, []).result() for _ in range(2)]
        futs = [engine.pool.submit(probe_batch, [t]) for t in tasks]   # one task a batch
        reports: list[dict[str, Any]] = [f.result() for f in futs]
    finally:
        engine.close()
    assert all(r["loads"] for r in first)     # the kernels were in place before a task
    last: dict[int, dict[str, Any]] = {}
    for r in reports:
        assert r["compiled_in_tasks"] == [], r   # no task compiled anything
        if r["tasks_run"] >= last.get(r["pid"], {"tasks_run": 0})["tasks_run"]:
            last[r["pid"]] = r
    assert sum(r["rows"] for r in reports) == 18 * 2
    assert 1 <= len(last) <= 2
    assert sum(r["tasks_run"] for r in last.values()) == 18
    assert max(r["tasks_run"] for r in last.values()) >= 9   # a worker ran many tasks
    for r in last.values():
        loads = r["loads"]
        assert any("search" in k for k in loads) and any("danger_kernel" in k for k in loads)
        # after all its tasks, each kernel signature was loaded or compiled exactly once
        assert all(c == [1] * len(c) for c in loads.values()), loads
