"""The agent's observation store and its durable log."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

from mavlink_bridge.observations import Observation
from mavplan.daemon.store import ObservationStore, StateLog, obs_from_record, obs_record


def obs(o: int, s: int) -> Observation:
    return Observation(o, s, 1000 * s, (((s, 1), bool(s % 2)),))


def test_store_dedupes_and_tracks_prefix() -> None:
    st = ObservationStore()
    assert st.add(obs(1, 0)) and st.add(obs(1, 2)) and not st.add(obs(1, 0))
    assert st.contiguous(1) == 1 and st.total == 2
    assert st.add(obs(1, 1))
    assert st.contiguous(1) == 3 and st.digest() == ((1, 3, 3),)


def test_missing_for_peer() -> None:
    st = ObservationStore()
    for s in range(5):
        st.add(obs(2, s))
    st.add(obs(3, 0))
    missing = st.missing_for({2: (3, 3)}, limit=10)
    assert [(m.observer, m.seq) for m in missing] == [(2, 3), (2, 4), (3, 0)]
    assert len(st.missing_for({}, limit=2)) == 2
    assert st.missing_for({2: (5, 5), 3: (1, 1)}, limit=10) == []


def test_gap_behind_a_lost_report_is_visible() -> None:
    full, gappy = ObservationStore(), ObservationStore()
    for s in (0, 2, 3):                       # seq 1 was lost for good
        full.add(obs(1, s))
    gappy.add(obs(1, 0))
    gappy.add(obs(1, 2))
    assert full.contiguous(1) == gappy.contiguous(1) == 1
    assert full.digest() != gappy.digest()   # the counts differ
    sent = full.missing_for({o: (n, c) for o, n, c in gappy.digest()}, limit=10)
    assert [(m.observer, m.seq) for m in sent] == [(1, 2), (1, 3)]


def test_record_round_trip() -> None:
    o = Observation(4, 17, 123456, (((1, 2), True), ((3, 4), False)), kind=2)
    assert obs_from_record(obs_record(o)) == o


def test_log_survives_sigkill(tmp_path: Path) -> None:
    path = tmp_path / "uav1.jsonl"
    code = (
        "import os, signal, sys\n"
        "from mavplan.daemon.store import StateLog\n"
        f"log = StateLog(__import__('pathlib').Path({str(path)!r}))\n"
        "for i in range(50):\n"
        "    log.append({'r': 'obs', 'i': i})\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n")
    res = subprocess.run([sys.executable, "-c", code], timeout=60)
    assert res.returncode == -9
    recs = StateLog.replay(path)
    assert [r["i"] for r in recs] == list(range(50))


def _log_cut_after_one_record(path: Path, cut: str) -> None:
    """A log of one whole record, then `cut`: a record the agent was killed writing."""
    log = StateLog(path)
    log.append({"r": "obs", "i": 1})
    log.close()
    with open(path, "a") as fh:
        fh.write(cut)


def test_cut_last_line_is_skipped(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    _log_cut_after_one_record(path, '{"r": "ob')
    assert StateLog.replay(path) == [{"r": "obs", "i": 1}]
    assert os.path.getsize(path) > 0


def test_record_after_a_cut_last_line_survives_the_next_replay(tmp_path: Path) -> None:
    path = tmp_path / "uav1.jsonl"
    _log_cut_after_one_record(path, '{"r": "obs", "i": 2, "c": [[1')
    log = StateLog(path)                              # the restarted agent
    log.append({"r": "obs", "i": 3})
    log.close()
    assert StateLog.replay(path) == [{"r": "obs", "i": 1}, {"r": "obs", "i": 3}]
    assert path.read_text().count("\n") == 2


def test_a_whole_last_record_that_lost_its_newline_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "uav1.jsonl"
    _log_cut_after_one_record(path, '{"r": "obs", "i": 2}')   # all but the newline
    assert StateLog.replay(path)[-1] == {"r": "obs", "i": 2}
    log = StateLog(path)
    log.append({"r": "obs", "i": 3})
    log.close()
    assert [r["i"] for r in StateLog.replay(path)] == [1, 2, 3]


def test_a_log_of_only_half_a_record_is_emptied_when_opened(tmp_path: Path) -> None:
    path = tmp_path / "uav1.jsonl"
    path.write_text('{"r": "ob')
    StateLog(path).close()
    assert path.read_bytes() == b""


def test_a_restart_over_a_cut_record_warns_once(tmp_path: Path, caplog) -> None:
    path = tmp_path / "uav1.jsonl"
    cut = '{"r": "obs", "i": 2, "c": [[1'
    _log_cut_after_one_record(path, cut)
    with caplog.at_level(logging.WARNING, logger="mavplan.daemon.store"):
        StateLog.replay(path)                          # what a restart does: replay, open
        StateLog(path).close()
    assert [r.getMessage() for r in caplog.records] == [
        f"{path}: the last record was cut by a crash ({len(cut)} bytes); removed"]


def test_an_unreadable_line_inside_a_log_is_reported(tmp_path: Path, caplog) -> None:
    path = tmp_path / "uav1.jsonl"
    path.write_text('{"r": "obs", "i": 1}\n{"r": "o\n{"r": "obs", "i": 3}\n')
    with caplog.at_level(logging.WARNING, logger="mavplan.daemon.store"):
        assert [r["i"] for r in StateLog.replay(path)] == [1, 3]
    assert [r.getMessage() for r in caplog.records] == [
        f"{path}:2: unreadable record skipped"]


def test_state_log_failed_write_leaves_whole_records_only(tmp_path: Path, monkeypatch) -> None:
    import errno

    import pytest

    from mavplan.daemon.store import StateLogError

    path = tmp_path / "uav1.jsonl"
    log = StateLog(path)
    log.append(obs_record(obs(1, 0)))
    real_write = os.write

    def half_then_full(fd: int, data: bytes) -> int:
        real_write(fd, data[: len(data) // 2])   # the disk filled up mid-record
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(StateLogError, match="No space left on device"):
        log.append(obs_record(obs(1, 1)))
    monkeypatch.undo()
    log.close()
    assert path.read_text().count("\n") == 1 and path.read_text().endswith("\n")
    assert [obs_from_record(r) for r in StateLog.replay(path)] == [obs(1, 0)]


def test_state_log_that_cannot_be_created_names_the_state_flag(tmp_path: Path) -> None:
    import pytest

    from mission_planner.errors import InputError

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InputError, match=r"^--state .*file: cannot write uav1.jsonl"):
        StateLog(blocker / "uav1.jsonl")
