"""`simulate(ahead=True)` searches some replans early on a worker thread; the flights,
sensing, priors, replan and search counts must equal searching each one when it comes."""

from __future__ import annotations

import pytest

from mission_planner.generator import GeneratorSpec, generate
from mission_planner.scenario import PlannerConfig, Scenario
from mission_planner.simulate import RunConfig, RunResult, simulate

CONFIGS = [RunConfig(PlannerConfig(w=0.5)), RunConfig(PlannerConfig(bound=1.2, search="larac")),
           RunConfig(PlannerConfig(w=0.3), lethal=True, seed=5)]


def _habitat(seed: int) -> Scenario:
    spec = GeneratorSpec(nx=18, ny=14, n_hostile=10, n_uavs=5,
                         layout=("rows", "clustered", "uniform")[seed % 3],
                         fleet=("random", "converge", "parallel")[seed % 3])
    return generate(spec, seed)


def _same(a: RunResult, b: RunResult) -> None:
    assert a.to_json() == b.to_json()
    assert a.visits == b.visits
    assert a.events == b.events


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: f"{c.label}-{c.lethal}")
def test_random_habitats_same_run_with_and_without_searching_ahead(
        seed: int, config: RunConfig) -> None:
    sc = _habitat(seed)
    _same(simulate(sc, config, ahead=True), simulate(sc, config, ahead=False))


def test_searches_ahead_are_used() -> None:
    """Desynchronised arrivals (random starts) leave instants decided in advance: some
    replans are answered by the search made ahead, and no search is counted twice."""
    sc = _habitat(0)
    cfg = RunConfig(PlannerConfig(w=0.5))
    early, plain = simulate(sc, cfg, ahead=True), simulate(sc, cfg, ahead=False)
    assert early.searched_ahead > 0
    assert plain.searched_ahead == 0
    assert early.searches == plain.searches
