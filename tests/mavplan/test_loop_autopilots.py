"""The mission loop with ArduPilot vehicles and emulated sensing, and a mixed fleet:
mavplan's SITL in ArduPilot mode and the daemon as processes, real UDP on 127.0.0.1."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest

from mavplan.demo import flights_from_report
from mission_planner.metrics import evaluate
from mission_planner.scenario import load_scenario
from tests.mavplan.loop_helpers import Loop, wait_daemon

pytestmark = pytest.mark.slow


def _fly(loop: Loop, sitl: list[str], daemon: list[str]) -> dict[str, Any]:
    loop.start_sitl("--speedup", "20", *sitl)
    d = loop.start_daemon("--exit-when-done", "--w", "0.5", *daemon)
    try:
        d.wait(timeout=150)
    except Exception:
        pytest.fail(f"daemon did not finish in 150 s\n{loop.logs()}")
    assert d.returncode == 0, loop.logs()
    rep = loop.report()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    return rep


def _assert_flown_paths(rep: dict[str, Any]) -> None:
    sc = load_scenario("small")
    for r in evaluate(sc, flights_from_report(rep)):
        assert r.arrived and r.path[0] == sc.uav(r.id).start and r.path[-1] == sc.uav(r.id).goal
        assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1
                   for a, b in zip(r.path, r.path[1:], strict=False))


def test_ardupilot_vehicles_with_emulated_sensing(loop: Loop) -> None:
    rep = _fly(loop, ["--autopilot", "ardupilot", "--no-sensor"], [])
    assert [u["autopilot"] for u in rep["uavs"]] == ["ardupilot"] * 3    # auto, from HEARTBEAT
    assert [u["sensor"] for u in rep["uavs"]] == ["emulated"] * 3        # auto: none sent
    _assert_flown_paths(rep)
    assert all(len(v["sensed"]) > 0 for u in rep["uavs"] for v in u["visits"][:1])
    assert sum(u["uploads"] for u in rep["uavs"]) > len(rep["uavs"])      # replaced in flight
    assert len({json.dumps(sorted(u["belief"])) for u in rep["uavs"]}) == 1


def test_mixed_px4_and_ardupilot_fleet_in_one_swarm(loop: Loop) -> None:
    # in lockstep: the simulation waits for the agents, so a loaded machine cannot make
    # the vehicles outrun their daemon (real-time flights of each kind are tested above)
    loop.start_sitl("--lockstep", "--autopilot", "px4,ardupilot,px4")
    d = loop.start_daemon("--exit-when-done", "--lockstep", "--w", "0.5", "--sensor", "vehicle")
    wait_daemon(d, 180, loop)
    assert d.returncode == 0, loop.logs()
    rep = loop.report()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    assert [u["autopilot"] for u in rep["uavs"]] == ["px4", "ardupilot", "px4"]
    _assert_flown_paths(rep)
    assert sum(u["uploads"] for u in rep["uavs"]) > len(rep["uavs"])
    assert len({json.dumps(sorted(u["belief"])) for u in rep["uavs"]}) == 1


def test_ardupilot_lockstep_with_emulated_sensing_equals_simulate(loop: Loop) -> None:
    """ArduPilot-mode vehicles that send no sensor reports, the agents sensing from
    GLOBAL_POSITION_INT: in lockstep the flights and the beliefs are `mavplan simulate`'s."""
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate

    # The agents listen before the vehicles boot, so they hear the boot's GPS_RAW_INT
    # without a fix. Ready at 5.01 s, between the GPS_RAW_INT of 5.0 s (no fix) and that
    # of 5.2 s, while step 0 holds time at 5.02 s: the agents learn of the fix only from
    # the status the vehicles send while time is held.
    d = loop.start_daemon("--exit-when-done", "--lockstep", "--w", "0.5", "--sensor",
                          "emulated")
    log = loop.tmp / "replan.log"
    deadline = time.monotonic() + 60
    while "step -1" not in (log.read_text() if log.exists() else ""):
        assert time.monotonic() < deadline and d.poll() is None, loop.logs()
        time.sleep(0.05)
    loop.start_sitl("--lockstep", "--autopilot", "ardupilot", "--no-sensor",
                    "--ready-after", "5.01")
    wait_daemon(d, 180, loop)
    rep = loop.report()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    assert [u["autopilot"] for u in rep["uavs"]] == ["ardupilot"] * 3
    assert [u["sensor"] for u in rep["uavs"]] == ["emulated"] * 3
    assert sum(u["uploads"] for u in rep["uavs"]) > len(rep["uavs"])   # replaced in flight
    sc = load_scenario("small")
    sim = simulate(sc, RunConfig(PlannerConfig(w=0.5)))
    flown = evaluate(sc, flights_from_report(rep), use_model_times=True)
    assert [u.to_json() for u in flown] == [u.to_json() for u in sim.uavs]
    truth = sorted([int(x), int(y), int(o)] for (x, y), o in sim.final_belief.observed_cells())
    assert all(sorted(u["belief"]) == truth for u in rep["uavs"])
