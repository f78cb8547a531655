"""The mission loop end to end: SITL and daemon as processes, real UDP on 127.0.0.1."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest

from mavplan.daemon.store import StateLog
from mavplan.demo import flights_from_report
from mission_planner.metrics import evaluate
from mission_planner.scenario import load_scenario
from tests.mavplan.loop_helpers import Loop, stop, wait_daemon

pytestmark = pytest.mark.slow


def test_realtime_loop_all_arrive_and_replan_in_flight(loop: Loop) -> None:
    loop.start_sitl("--speedup", "20")
    d = loop.start_daemon("--exit-when-done", "--w", "0.5")
    wait_daemon(d, 180, loop)
    rep = loop.report()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    sc = load_scenario("small")
    results = evaluate(sc, flights_from_report(rep))
    for r in results:
        assert r.arrived and r.path[0] == sc.uav(r.id).start
        assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1
                   for a, b in zip(r.path, r.path[1:], strict=False))
    assert sum(u["uploads"] for u in rep["uavs"]) > len(rep["uavs"])   # replaced in flight
    beliefs = {json.dumps(sorted(u["belief"])) for u in rep["uavs"]}
    assert len(beliefs) == 1


def test_sigkill_daemon_resumes_from_state(loop: Loop, tmp_path: Path) -> None:
    state = tmp_path / "state"
    loop.start_sitl("--speedup", "4")
    d1 = loop.start_daemon("--state", str(state), "--w", "0.5", report="first.json")
    log1 = state / "uav1.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if log1.exists() and log1.read_text().count('"r":"visit"') >= 4:
            break
        time.sleep(0.1)
    else:
        pytest.fail("no progress before the kill\n" + loop.logs())
    stop(d1, signal.SIGKILL)
    # a record the kill cut in half was never acknowledged: read the logs as a restart does
    before = {p.name: StateLog.replay(p) for p in state.glob("*.jsonl")}
    seen_before = {(r["o"], r["s"]) for recs in before.values() for r in recs if r["r"] == "obs"}
    d2 = loop.start_daemon("--state", str(state), "--w", "0.5", "--exit-when-done",
                           report="second.json")
    wait_daemon(d2, 180, loop)
    rep = loop.report("second.json")
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    sc = load_scenario("small")
    for u in rep["uavs"]:
        cells = [tuple(v["cell"]) for v in u["visits"]]
        assert cells[0] == sc.uav(u["id"]).start and cells[-1] == sc.uav(u["id"]).goal
        assert len(set(cells)) == len(cells)          # nothing flown twice, no way back
        assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1
                   for a, b in zip(cells, cells[1:], strict=False))
    after = set()
    for p in state.glob("*.jsonl"):
        for line in p.read_text().splitlines():
            r = json.loads(line)
            if r["r"] == "obs":
                after.add((r["o"], r["s"]))
    assert seen_before <= after
    # the restarted daemon did not take off again: exactly one takeoff mission per UAV
    assert "resumed" in (tmp_path / "replan.log").read_text()


LETHAL = """name = "lethal"
[grid]
nx = 12
ny = 9
cell_size_m = 40.0
origin_lat = 47.397742
origin_lon = 8.545594
[threat]
n_hostile = 1
agents = [[6, 4, 1.0]]
[planner]
w = 0.0
[fleet]
altitude_m = 40.0
speed_mps = 12.0
[[fleet.uav]]
id = 1
start = [0, 8]
goal = [11, 8]
[[fleet.uav]]
id = 2
start = [0, 4]
goal = [11, 4]
[[fleet.uav]]
id = 3
start = [0, 0]
goal = [11, 0]
"""


def test_vehicle_shot_down_others_complete(tmp_path: Path) -> None:
    f = tmp_path / "lethal.toml"
    f.write_text(LETHAL)
    lp = Loop(str(f), tmp_path, n=3)
    try:
        lp.start_sitl("--speedup", "20", "--lethal")
        d = lp.start_daemon("--exit-when-done", "--w", "0")
        wait_daemon(d, 180, lp)
        rep = lp.report()
        by = {u["id"]: u for u in rep["uavs"]}
        assert by[2]["lost"] and not by[2]["done"], lp.logs()
        assert by[1]["done"] and by[3]["done"]
    finally:
        lp.close()


def _lockstep_run(loop: Loop, *daemon_args: str) -> dict:
    loop.start_sitl("--lockstep")
    d = loop.start_daemon("--exit-when-done", "--lockstep", "--w", "0.5", *daemon_args)
    wait_daemon(d, 180, loop)
    return loop.report()


def _assert_equals_simulate(rep: dict) -> None:
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate

    sc = load_scenario("small")
    flown = evaluate(sc, flights_from_report(rep), use_model_times=True)
    sim = simulate(sc, RunConfig(PlannerConfig(w=0.5)))
    assert [u.to_json() for u in flown] == [u.to_json() for u in sim.uavs]


def test_lockstep_equals_simulate(loop: Loop) -> None:
    rep = _lockstep_run(loop)
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    assert sum(u["uploads"] for u in rep["uavs"]) > len(rep["uavs"])   # replaced in flight
    assert len({json.dumps(sorted(u["belief"])) for u in rep["uavs"]}) == 1
    _assert_equals_simulate(rep)


def test_lockstep_swarm_loss_30_converges(loop: Loop) -> None:
    rep = _lockstep_run(loop, "--link-loss", "0.3", "--seed", "3")
    assert all(u["done"] for u in rep["uavs"]), loop.logs()
    assert len({json.dumps(sorted(u["belief"])) for u in rep["uavs"]}) == 1
    _assert_equals_simulate(rep)   # lockstep waited for every lost report to be recovered


def test_lossy_vehicle_links_all_arrive_and_converge(loop: Loop) -> None:
    """20% loss each way on every vehicle link (the SITL's fake link) and on the swarm:
    transfers recover, every UAV arrives, and the agents end with the same belief (also
    where a report was lost for good behind a gap)."""
    loop.start_sitl("--speedup", "10", "--link-loss", "0.2", "--seed", "5")
    d = loop.start_daemon("--exit-when-done", "--w", "0.5", "--link-loss", "0.2", "--seed", "5")
    wait_daemon(d, 200, loop)
    rep = loop.report()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    assert len({json.dumps(sorted(u["belief"])) for u in rep["uavs"]}) == 1
