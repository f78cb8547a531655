"""plan_fleet: the fleet's plans from one belief, and RunConfig composing PlannerConfig."""

from __future__ import annotations

from dataclasses import replace

import pytest

from mission_planner.fleet_plan import plan_fleet
from mission_planner.habitat import Belief
from mission_planner.scenario import PlannerConfig, load_scenario
from mission_planner.simulate import RunConfig, simulate


def test_default_config_is_the_scenarios_planner_table() -> None:
    sc = load_scenario("small")
    plan = plan_fleet(sc)
    assert plan.config == RunConfig.from_scenario(sc)
    assert plan.config.planner.bound == sc.planner.bound
    assert list(plan.choices) == sorted(u.id for u in sc.fleet.uavs)
    for uid, path in plan.paths.items():
        assert path[0] == sc.uav(uid).start and path[-1] == sc.uav(uid).goal


def test_a_planner_config_means_a_run_with_it() -> None:
    sc = load_scenario("small")
    pc = PlannerConfig(w=0.0)
    assert plan_fleet(sc, pc).paths == plan_fleet(sc, RunConfig(planner=pc)).paths
    assert plan_fleet(sc, pc).config.planner == pc


def test_weights_change_the_plan() -> None:
    sc = load_scenario("small")
    shortest = plan_fleet(sc, PlannerConfig(w=0.0))
    safest = plan_fleet(sc, PlannerConfig(w=1.0))
    assert all(shortest.choices[i].chosen.length <= safest.choices[i].chosen.length
               for i in shortest.choices)
    assert shortest.paths != safest.paths


def test_hindsight_paths_from_the_final_belief_reach_goals() -> None:
    sc = load_scenario("small")
    run = simulate(sc, RunConfig(PlannerConfig(w=1.0)))
    hind = plan_fleet(sc, run.config, run.final_belief)
    before = plan_fleet(sc, run.config, Belief.from_scenario(sc))
    assert set(hind.paths) == {u.id for u in sc.fleet.uavs}
    assert all(p[-1] == sc.uav(i).goal for i, p in hind.paths.items())
    assert before.paths == plan_fleet(sc, run.config).paths


def test_uav_ids_plan_a_subset_the_same_way() -> None:
    sc = load_scenario("small")
    full = plan_fleet(sc)
    first = sc.fleet.uavs[0].id
    alone = plan_fleet(sc, uav_ids=[first])
    assert list(alone.paths) == [first]
    assert alone.paths[first] == full.paths[first]
    with pytest.raises(KeyError, match="no UAV 99"):
        plan_fleet(sc, uav_ids=[99])


def test_run_config_composes_the_planner_settings() -> None:
    sc = load_scenario("small")
    cfg = RunConfig.from_scenario(sc, cost="survival", search=None, lethal=True, seed=4)
    assert cfg.planner == replace(sc.planner, cost="survival",
                                  w=None if sc.planner.bound is not None else sc.planner.fixed_w)
    assert (cfg.lethal, cfg.seed) == (True, 4)
    assert RunConfig(PlannerConfig(w=0.5)).label == "w=0.5"
    assert RunConfig(PlannerConfig(bound=1.3)).label == "bound 1.3"
    assert RunConfig().label == "w=1"
