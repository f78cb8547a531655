"""A campaign killed mid-run loses nothing and repeats nothing with --resume; Ctrl-C keeps
what finished."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from mavplan.experiments.results import ResultStore
from mavplan.experiments.spec import load_spec
from mavplan.experiments.tasks import expand
from tests.mavplan.experiments.helpers import mavplan, stored_rows, write_spec


def _as_from_a_terminal() -> None:
    """In the child, before exec: Ctrl-C's default action, as in a terminal. A suite run
    as a background job (`... &` in a script) has SIGINT ignored, and an ignored signal
    stays ignored across exec: the campaign would rightly ignore it too."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(spec: Path, out: Path) -> subprocess.Popen[str]:
    # its own session, so that the signal reaches the campaign and its worker processes
    return subprocess.Popen([sys.executable, "-m", "mavplan", "experiment", str(spec),
                             "--workers", "1", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_as_from_a_terminal)


def _wait_for_results(out: Path, proc: subprocess.Popen[str], deadline_s: float = 180) -> None:
    deadline = time.monotonic() + deadline_s
    while not ResultStore(out).has_results():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no results appeared"
        time.sleep(0.05)


@pytest.mark.slow
def test_sigkill_then_resume_runs_every_task_once(tmp_path: Path) -> None:
    spec = write_spec(tmp_path, seeds=15)
    total = len(expand(load_spec(str(spec))))
    out = tmp_path / "out"
    proc = _start(spec, out)
    try:
        _wait_for_results(out, proc)
        os.killpg(proc.pid, signal.SIGKILL)   # the campaign and its workers, by group id
    finally:
        proc.communicate(timeout=30)
    before = ResultStore(out).done_tasks()
    assert 0 < len(before) < total
    res = mavplan("experiment", str(spec), "--workers", "1", "--out", str(out), "--resume")
    assert res.returncode == 0, res.stderr
    counts = Counter(r["task"] for r in stored_rows(out))
    assert sorted(counts) == sorted(t.id for t in expand(load_spec(str(spec))))
    assert set(counts.values()) == {2}   # each task's 2 UAV rows, exactly once
    assert f"{len(before)} tasks were already done" in res.stderr


@pytest.mark.slow
def test_ctrl_c_stops_and_keeps_finished_tasks(tmp_path: Path) -> None:
    # far more tasks than can finish between the first result and the signal, however
    # loaded the machine (15 seeds could all finish first, and the campaign exit 0)
    spec = write_spec(tmp_path, seeds=2000)
    out = tmp_path / "out"
    proc = _start(spec, out)
    try:
        _wait_for_results(out, proc)
        os.killpg(proc.pid, signal.SIGINT)    # what Ctrl-C in a terminal sends
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, err
    assert "run again with --resume" in err and "Traceback" not in err
    assert 0 < len(ResultStore(out).done_tasks()) < 2 * 2000
