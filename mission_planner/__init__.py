"""Pure planning computation for mavplan: habitat, danger maps, search, missions.

Nothing in this package opens a socket or starts a thread; the bridge, the SITL and
the daemon build on it. The public API (docs/api.md), from a scenario to mission files::

    import mission_planner as mp

    scenario = mp.load_scenario("small")
    plan = mp.plan_fleet(scenario)                       # the scenario's [planner]
    for uav_id, path in plan.paths.items():
        built = mp.build_mission(scenario, uav_id, path, "px4")
        mp.write_plan(f"uav{uav_id}.plan", mp.make_plan(built.items, built.home, "px4"))
    run = mp.simulate(scenario, mp.RunConfig(mp.PlannerConfig(bound=1.3)))

Names are imported on first use, so `import mission_planner` does not load numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mission_planner.lazy_exports import install

if TYPE_CHECKING:
    from mission_planner.errors import InputError, MissionFileError, ScenarioError
    from mission_planner.fleet_plan import FleetPlan, plan_fleet
    from mission_planner.habitat import Belief
    from mission_planner.mission_builder import MissionBuild, build_mission
    from mission_planner.mission_items import MissionItem
    from mission_planner.plan_file import PlanData, make_plan, read_plan, write_plan
    from mission_planner.scenario import PlannerConfig, Scenario, load_scenario
    from mission_planner.simulate import RunConfig, RunResult, UavResult, simulate
    from mission_planner.wpl_file import read_wpl, write_wpl

__version__ = "0.1.0"

_WHERE = {
    "load_scenario": "scenario", "Scenario": "scenario", "PlannerConfig": "scenario",
    "Belief": "habitat",
    "plan_fleet": "fleet_plan", "FleetPlan": "fleet_plan",
    "simulate": "simulate", "RunConfig": "simulate", "RunResult": "simulate",
    "UavResult": "simulate",
    "build_mission": "mission_builder", "MissionBuild": "mission_builder",
    "MissionItem": "mission_items",
    "write_plan": "plan_file", "read_plan": "plan_file", "make_plan": "plan_file",
    "PlanData": "plan_file",
    "write_wpl": "wpl_file", "read_wpl": "wpl_file",
    "InputError": "errors", "ScenarioError": "errors", "MissionFileError": "errors",
}

__all__ = [
    "Belief", "FleetPlan", "InputError", "MissionBuild", "MissionFileError", "MissionItem",
    "PlanData", "PlannerConfig", "RunConfig", "RunResult", "Scenario", "ScenarioError",
    "UavResult", "__version__", "build_mission", "load_scenario", "make_plan", "plan_fleet",
    "read_plan", "read_wpl", "simulate", "write_plan", "write_wpl",
]

__getattr__, __dir__ = install(__name__, _WHERE)
