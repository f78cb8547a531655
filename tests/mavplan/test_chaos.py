"""Chaos in the loop, a short fixed-seed pass (docs/testing.md, Chaos): the SITL killed and
restarted, the swarm partitioned and healed, every link bad, the state directory on a
read-only or full disk, a forged-packet flood at a signed swarm port. Each case asserts
its outcome and that nothing acknowledged was lost. benchmarks/bench_chaos.py runs the
same cases longer and timed."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.mavplan import chaos
from tests.mavplan.loop_helpers import PY, Loop

pytestmark = pytest.mark.slow


def test_sitl_killed_and_restarted_mid_flight_vehicles_finish(loop: Loop) -> None:
    r = chaos.sitl_restart(loop, speedup=10, after_visits=3, down_s=0.5, timeout=240,
                           fail=pytest.fail)
    assert r.returncodes == [0], loop.logs()
    assert r.all_done, loop.logs()
    by = {u["id"]: u for u in r.uavs}
    assert by[1]["vehicle_restarts"] == 1, loop.logs()     # in flight at the kill
    assert r.acknowledged and not r.lost, r.summary()


def test_swarm_partitioned_then_healed_beliefs_converge(loop: Loop) -> None:
    r = chaos.partition(loop, speedup=6, after_visits=2, cut_s=3.0, timeout=240,
                        fail=pytest.fail)
    assert r.returncodes == [0, 0, 0], loop.logs()
    assert r.all_done, loop.logs()
    # converged after the heal (the harness polls every log until each holds everything
    # any agent held at the heal), and ends with one belief
    assert r.extra["converge_s"] >= 0
    assert len({str(sorted(u["belief"])) for u in r.uavs}) == 1, r.summary()
    assert r.acknowledged and not r.lost, r.summary()


def test_a_third_of_the_packets_lost_and_100ms_latency_on_every_link_fleet_completes(
        loop: Loop) -> None:
    # the suite's short pass; benchmarks/bench_chaos.py flies 50% loss and 200 ms
    r = chaos.bad_links(loop, speedup=10, loss=0.33, latency_ms=100, seed=7, timeout=400,
                        fail=pytest.fail)
    assert r.returncodes == [0], loop.logs()
    assert r.all_done, loop.logs()
    assert r.acknowledged and not r.lost, r.summary()


def test_state_dir_read_only_is_one_error_line_and_nothing_written(tmp_path: Path) -> None:
    state = tmp_path / "state"
    with chaos.read_only_dir(state) as ok:
        if not ok:
            pytest.skip("cannot make a read-only directory here (root without chattr)")
        p = subprocess.run(PY + ["replan", "small", "--state", str(state),
                                 "--ready-timeout", "1"],
                           capture_output=True, text=True, timeout=120)
        listing = sorted(x.name for x in state.iterdir())
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mavplan: error: --state ")
    assert str(state) in lines[0]
    assert "Traceback" not in p.stderr
    assert listing == []


def test_state_dir_on_a_full_disk_fails_clearly_without_half_records(loop: Loop) -> None:
    state = loop.tmp / "state"
    with chaos.full_disk(state, size_kb=12) as ok:
        if not ok:
            pytest.skip("cannot mount a small tmpfs here (needs root)")
        r = chaos.full_disk_run(loop, state, speedup=8, timeout=240, fail=pytest.fail)
        records = chaos.state_records(state)     # raises on half a record
    log = (loop.tmp / "replan.log").read_text()
    errors = [line for line in log.splitlines() if line.startswith("error: uav")]
    assert r.returncodes == [1] and errors, loop.logs()
    assert all("No space left on device" in e and "state log" in e for e in errors), errors
    assert sum(len(v) for v in records.values()) > 0
    assert not r.lost, r.summary()


def test_forged_packet_flood_at_a_signed_swarm_port_rejected_and_counted(loop: Loop) -> None:
    r = chaos.signed_run(loop, speedup=10, flood_rate=200, timeout=240, fail=pytest.fail)
    assert r.returncodes == [0], loop.logs()
    assert r.all_done, loop.logs()
    assert r.extra["flood_sent"] > 0
    assert r.extra["unsigned_rejected"] > 0 and r.extra["bad_signature_rejected"] > 0
    assert r.extra["forged_accepted"] == 0
    assert r.acknowledged and not r.lost, r.summary()


def test_a_log_read_while_written_leaves_out_its_unfinished_last_line(tmp_path: Path) -> None:
    state = tmp_path / "state"
    state.mkdir()
    (state / "uav1.jsonl").write_text('{"r":"obs","o":1,"s":0}\n{"r":"obs","o":1,"s"')
    assert chaos.acknowledged(state, live=True) == {(1, 0)}
    with pytest.raises(AssertionError, match="half a record"):
        chaos.acknowledged(state)    # once the agents are done, half a record is a fault
