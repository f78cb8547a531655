"""The lockstep loop over a scenario's `[comms]` link (range, latency, loss on simulated
time between the agents): the same flights and Table 2 rows as `simulate`."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from mavplan.daemon.comms_link import CLOCK_TOLERANCE_S
from mavplan.demo import flights_from_report, heard_from_report
from mission_planner.metrics import evaluate
from mission_planner.scenario import CommsConfig, PlannerConfig, load_scenario
from mission_planner.simulate import RunConfig, simulate
from tests.mavplan.loop_helpers import Loop, wait_daemon

pytestmark = pytest.mark.slow


def _lockstep_with_comms(tmp_path: Path, comms: str) -> tuple[list[Any], list[Any]]:
    small = (Path(__file__).parents[2] / "mission_planner" / "scenarios" / "small.toml")
    scenario = tmp_path / "small-comms.toml"
    scenario.write_text(small.read_text() + "\n[comms]\n" + comms + "\n")
    lp = Loop(str(scenario), tmp_path, n=3)
    try:
        lp.start_sitl("--lockstep")
        d = lp.start_daemon("--exit-when-done", "--lockstep", "--w", "0.5")
        wait_daemon(d, 240, lp)
        rep = lp.report()
    finally:
        lp.close()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), lp.logs()
    sc = load_scenario(str(scenario))
    flown = evaluate(sc, flights_from_report(rep), use_model_times=True,
                     heard=heard_from_report(rep), heard_tolerance_s=CLOCK_TOLERANCE_S)
    sim = simulate(sc, RunConfig(PlannerConfig(w=0.5)))
    plain = simulate(load_scenario("small"), RunConfig(PlannerConfig(w=0.5)))
    assert [u.path for u in sim.uavs] != [u.path for u in plain.uavs]
    return [u.to_json() for u in flown], [u.to_json() for u in sim.uavs]


def _simulated(comms: dict[str, Any]) -> list[Any]:
    sc = dataclasses.replace(load_scenario("small"), comms=CommsConfig(**comms))
    return [u.to_json() for u in simulate(sc, RunConfig(PlannerConfig(w=0.5))).uavs]


def test_lockstep_with_latency_equals_simulate(tmp_path: Path) -> None:
    flown, sim = _lockstep_with_comms(tmp_path, "latency_s = 1.3")
    assert flown == sim    # paths, prior and posterior sums, replans: every Table 2 field


def test_lockstep_with_range_relay_and_loss_equals_simulate(tmp_path: Path) -> None:
    flown, sim = _lockstep_with_comms(
        tmp_path, "range_m = 200.0\nrelay = true\nlatency_s = 0.9\nloss = 0.2")
    assert flown == sim
    # range and loss mattered: the same latency over a perfect link flies otherwise
    assert sim != _simulated({"latency_s": 0.9})


def test_lockstep_with_recovery_equals_simulate(tmp_path: Path) -> None:
    # retries every 0.25 s of many lost reports, no latency: arrivals and retries fall
    # within one 20 ms physics step of each other and of cell centres; each is acted on
    # at its own instant, so every UAV's replan count equals the simulation's
    comms = {"range_m": 200.0, "relay": True, "latency_s": 0.0, "loss": 0.6,
             "recovery": True, "retry_s": 0.25}
    flown, sim = _lockstep_with_comms(tmp_path, "\n".join(
        f"{k} = {str(v).lower() if isinstance(v, bool) else v}" for k, v in comms.items()))
    assert flown == sim
    # recovery mattered: without it the same lossy link flies otherwise
    assert sim != _simulated({**comms, "recovery": False})
