"""Local worker processes and a Dask cluster give the rows of a serial run."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mavplan.cli import main
from tests.conftest import free_tcp_port
from tests.mavplan.experiments.helpers import (
    serial_rows,
    stored_rows,
    write_spec,
)


def _same(a: list[dict[str, object]], b: list[dict[str, object]]) -> bool:
    def norm(rows: list[dict[str, object]]) -> list[dict[str, object]]:
        return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                 for k, v in r.items()} for r in rows]
    return norm(a) == norm(b)


@pytest.mark.slow
def test_two_workers_equal_serial_row_for_row(tmp_path: Path) -> None:
    spec = write_spec(tmp_path, seeds=2, factors="comm_range_m = [0.0, \"inf\"]")
    out = tmp_path / "out"
    assert main(["experiment", str(spec), "--workers", "2", "--out", str(out)]) == 0
    rows = stored_rows(out)
    assert len(rows) == 3 * 2 * 2 * 2   # modes x seeds x ranges x UAVs
    assert _same(rows, serial_rows(spec))
    assert (out / "summary.md").is_file() and (out / "summary.csv").is_file()
    assert (out / "danger_time_vs_w.png").is_file() and (out / "comms.png").is_file()


def _dask_bin() -> str:
    exe = Path(sys.executable).with_name("dask")
    return str(exe) if exe.exists() else (shutil.which("dask") or "dask")


@pytest.mark.slow
def test_dask_cluster_gives_the_local_rows(tmp_path: Path) -> None:
    from distributed import Client

    spec = write_spec(tmp_path, seeds=2)
    port = free_tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    try:
        procs.append(subprocess.Popen(
            [_dask_bin(), "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], cwd=tmp_path, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL))
        procs.append(subprocess.Popen(
            [_dask_bin(), "worker", address, "--nworkers", "1", "--nthreads", "1",
             "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"], cwd=tmp_path,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 120
        while True:  # the scheduler takes a moment to listen
            try:
                with Client(address, timeout=5) as c:
                    c.wait_for_workers(1, timeout=max(1.0, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        out = tmp_path / "dask"
        assert main(["experiment", str(spec), "--scheduler", address, "--out", str(out)]) == 0
        assert len(stored_rows(out)) == 3 * 2 * 2
        assert _same(stored_rows(out), serial_rows(spec))  # = the local engine's, above
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


_RELEASE = threading.Event()


def _blocked(_batch: list[object]) -> tuple[list[dict[str, object]], float]:
    _RELEASE.wait(60)   # a batch far longer than a wait may last (in-process worker)
    return [], 60.0


@pytest.mark.slow
def test_dask_wait_returns_while_a_batch_runs_and_a_cancel_stops_it() -> None:
    from distributed import LocalCluster

    from mavplan.experiments import engines

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                      host="127.0.0.1", scheduler_port=0, dashboard_address=None) as cluster:
        eng = engines.DaskEngine(cluster.scheduler_address)
        fut = eng.client.submit(_blocked, [], pure=False)   # as `submit` does, blocked
        got: list[tuple[set[object], set[object]]] = []
        t = threading.Thread(target=lambda: got.append(eng.wait_any({fut})), daemon=True)
        t.start()
        try:
            t.join(timeout=20)   # a wait without a timeout would still be blocked here
            assert not t.is_alive() and got == [(set(), {fut})]
            eng.close(cancel=True)
            assert fut.status == "cancelled"
        finally:
            _RELEASE.set()   # the worker's thread, so that the cluster closes at once
