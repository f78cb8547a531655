"""Plans for a whole fleet from one belief: the one recipe behind `mavplan plan`, the
hindsight paths of `mavplan simulate --figures` and the benchmarks (docs/api.md).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from mission_planner.habitat import Belief
from mission_planner.scenario import Cell, PlannerConfig, Scenario
from mission_planner.simulate import MissionPlanner, RunConfig
from mission_planner.sweep import PlanChoice, l_min


@dataclass(frozen=True)
class FleetPlan:
    """What `plan_fleet` chose: one PlanChoice per UAV id (in increasing id), the settings
    and the distance normaliser psi the costs were computed with."""

    config: RunConfig
    psi: float
    choices: dict[int, PlanChoice]

    @property
    def paths(self) -> dict[int, list[Cell]]:
        """Each UAV's chosen grid path, start to goal."""
        return {uid: c.chosen.path for uid, c in self.choices.items()}


def run_config(scenario: Scenario, config: RunConfig | PlannerConfig | None) -> RunConfig:
    """`config` as a RunConfig: None means the scenario's [planner] table."""
    if config is None:
        return RunConfig.from_scenario(scenario)
    if isinstance(config, PlannerConfig):
        return RunConfig(planner=config)
    return config


def plan_fleet(scenario: Scenario, config: RunConfig | PlannerConfig | None = None,
               belief: Belief | None = None, *,
               uav_ids: Iterable[int] | None = None) -> FleetPlan:
    """Plan every UAV from its start to its goal on one belief, before take-off.

    Parameters
    ----------
    scenario : Scenario
        From `load_scenario`.
    config : RunConfig or PlannerConfig, optional
        A fixed w, or a time bound and the search that honours it (docs/model.md#edge-cost,
        docs/model.md#time-bound). None: the scenario's [planner] table.
    belief : Belief, optional
        What is known of the cells. None: the scenario's intel before take-off; give a
        run's `final_belief` for the paths hindsight would have chosen.
    uav_ids : iterable of int, optional
        Plan only these UAVs (default: the whole fleet).

    Returns
    -------
    FleetPlan
        The choice per UAV id; `.paths` gives the cell paths.

    Raises
    ------
    KeyError
        A UAV id of `uav_ids` is not in the scenario's fleet.
    """
    cfg = run_config(scenario, config)
    known = Belief.from_scenario(scenario) if belief is None else belief
    uavs = sorted(scenario.fleet.uavs, key=lambda u: u.id)
    if uav_ids is not None:
        wanted = set(uav_ids)
        missing = wanted - {u.id for u in uavs}
        if missing:
            raise KeyError(f"no UAV {min(missing)} in scenario {scenario.name!r}")
        uavs = [u for u in uavs if u.id in wanted]
    mp = MissionPlanner(scenario, cfg)
    requests = [mp.request(u.start, u.goal, l_min(u.start, u.goal), 0.0) for u in uavs]
    choices = mp.plan(known.danger(), requests) if requests else []
    return FleetPlan(config=cfg, psi=mp.psi,
                     choices={u.id: c for u, c in zip(uavs, choices, strict=True)})
