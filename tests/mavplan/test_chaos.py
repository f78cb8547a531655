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
    r = chaos.sitl_restart(loop, speedup=8, after_visits=3, down_s=0.5, timeout=240,
                           fail=pytest.fail)
    assert r.returncodes == [0], loop.logs()
    assert r.all_done, loop.logs()
    by = {u["id"]: u for u in r.uavs}
    assert by[1]["vehicle_restarts"] == 1, loop.logs()     # in flight at the kill
    assert r.acknowledged and not r.lost, r.summary()
