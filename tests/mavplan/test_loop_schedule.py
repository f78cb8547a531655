"""A scheduled planner change in the lockstep loop (SITL and daemon as processes, real UDP
on 127.0.0.1): the daemon adopts it where `mavplan simulate` does, and the flights, the
replans and the change records equal the simulation's."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest

from mavplan.demo import flights_from_report
from mission_planner.metrics import evaluate
from mission_planner.scenario import load_scenario
from mission_planner.simulate import RunConfig, simulate
from tests.mavplan.loop_helpers import Loop, wait_daemon

pytestmark = pytest.mark.slow

SCHEDULE = """
[[planner.change]]          # the whole fleet: from the bound to the shortest paths
t_s = 5.0
w = 0.0

[[planner.change]]          # UAV 2 only: back to a bound, the length flown counting
t_s = 14.0
uav = 2
w = -1
bound = 1.5
"""


def scenario_file(tmp_path: Path) -> Path:
    base = resources.files("mission_planner.scenarios").joinpath("small.toml").read_text()
    head, sep, fleet = base.partition("\n[fleet]")
    f = tmp_path / "small-late.toml"
    f.write_text(head + "\n" + SCHEDULE + sep + fleet)
    return f


def test_lockstep_with_scheduled_changes_equals_simulate(tmp_path: Path) -> None:
    f = scenario_file(tmp_path)
    sc = load_scenario(f)
    sim = simulate(sc, RunConfig.from_scenario(sc))
    assert {c.effect for c in sim.changes} >= {"bound 1.3 -> w 0", "w 0 -> bound 1.5"}

    lp = Loop(str(f), tmp_path, n=3)
    try:
        lp.start_sitl("--lockstep")
        d = lp.start_daemon("--exit-when-done", "--lockstep")
        wait_daemon(d, 180, lp)
        rep = lp.report()
    finally:
        lp.close()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), lp.logs()
    flown = evaluate(sc, flights_from_report(rep), use_model_times=True)
    assert [u.to_json() for u in flown] == [u.to_json() for u in sim.uavs]   # replans too
    got = sorted((c for u in rep["uavs"] for c in u["schedule"]),
                 key=lambda c: (c["applied_s"], c["uav"]))
    assert got == [c.to_json() for c in sim.changes]
    triggers = [r["trigger"] for u in rep["uavs"] for r in u["replans"]]
    assert sum("change: " in t for t in triggers) == len(
        {(c.uav, c.applied_s) for c in sim.changes})


def test_realtime_loop_follows_the_schedule(tmp_path: Path) -> None:
    """In real time the agents adopt the changes at their cell centres too, and replan."""
    f = scenario_file(tmp_path)
    lp = Loop(str(f), tmp_path, n=3)
    try:
        lp.start_sitl("--speedup", "20")
        d = lp.start_daemon("--exit-when-done")
        wait_daemon(d, 180, lp)
        rep = lp.report()
    finally:
        lp.close()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), lp.logs()
    for u in rep["uavs"]:
        fleet_change = [c for c in u["schedule"] if c["t_s"] == 5.0]
        assert len(fleet_change) == 1 and fleet_change[0]["effect"] == "bound 1.3 -> w 0"
        assert fleet_change[0]["applied_s"] >= 5.0
        assert any("change: " in r["trigger"] for r in u["replans"]), u["replans"]
    by = {u["id"]: u for u in rep["uavs"]}
    assert [c["effect"] for c in by[2]["schedule"]][-1] == "w 0 -> bound 1.5"
