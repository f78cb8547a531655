"""The lockstep mission loop with MAVLink 2 signing on every link (issue 4 item 1):
`mavplan sitl --key K` and `mavplan replan --key K` as processes, real UDP on 127.0.0.1."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavlink_bridge.signing import write_key
from mavplan.demo import flights_from_report
from mission_planner.metrics import evaluate
from mission_planner.scenario import load_scenario
from tests.mavplan.loop_helpers import Loop, stop

pytestmark = pytest.mark.slow


def test_signed_lockstep_loop_completes_and_equals_simulate(loop: Loop, tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    write_key(key)
    sitl = loop.start_sitl("--lockstep", "--key", str(key))
    d = loop.start_daemon("--lockstep", "--key", str(key), "--exit-when-done", "--w", "0.5")
    try:
        d.wait(timeout=180)
    except Exception:
        pytest.fail(f"daemon did not finish in 180 s\n{loop.logs()}")
    assert d.returncode == 0, loop.logs()
    rep = loop.report()
    assert len(rep["uavs"]) == 3
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate

    sc = load_scenario("small")
    flown = evaluate(sc, flights_from_report(rep), use_model_times=True)
    assert [u.to_json() for u in flown] == [u.to_json() for u in simulate(
        sc, RunConfig(PlannerConfig(w=0.5))).uavs]
    stop(sitl)
    log = (tmp_path / "sitl.log").read_text()
    assert "signed" in log and "sig-rejected 0" in log.splitlines()[-1], log[-2000:]
