"""`simulate` defers and skips searches; its flights equal replanning everyone at once.

The reference below is the plain event loop of docs/model.md (timing): at each instant
with something learned, every active UAV is replanned at once, from its cell or, between
two centres, from the cell it flies to. `simulate` makes fewer searches (a UAV between
centres is searched only on arriving, and not at all when it learns on arriving); the
flights, sensing, priors and replan counts must be the same.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pytest

from mission_planner.generator import GeneratorSpec, generate
from mission_planner.habitat import Belief, sense_block, truth_danger, truth_occupancy
from mission_planner.scenario import Cell, PlannerConfig, Scenario, UavSpec, load_scenario
from mission_planner.simulate import (
    SAME_INSTANT_S,
    MissionPlanner,
    RunConfig,
    simulate,
    step_length,
)
from mission_planner.sweep import l_min


@dataclass
class _Flyer:
    spec: UavSpec
    plan: list[Cell]
    flown: float = 0.0
    t_next: float = 0.0
    entered: list[Cell] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    prior: list[float] = field(default_factory=list)
    done: bool = False
    lost: bool = False
    replans: int = 0


def eager(scenario: Scenario, config: RunConfig) -> dict[int, tuple[object, ...]]:
    """Every active UAV replanned at every instant something is learned."""
    belief = Belief.from_scenario(scenario)
    truth = truth_occupancy(scenario.grid, scenario.threat)
    p_truth = truth_danger(scenario)
    mp = MissionPlanner(scenario, config)
    rng = np.random.default_rng(config.seed)
    cell_m = scenario.grid.cell_size_m
    fl = sorted((_Flyer(u, [u.start], entered=[u.start], times=[0.0])
                 for u in scenario.fleet.uavs), key=lambda f: f.spec.id)

    def replan(group: list[_Flyer], now: float, count: bool = True) -> None:
        heads, reqs = [], []
        for f in group:
            if len(f.plan) > 1 and f.t_next - now > SAME_INSTANT_S:
                heads.append([f.plan[0]])
                origin, flown = f.plan[1], f.flown + step_length(f.plan[0], f.plan[1])
            else:
                heads.append([])
                origin, flown = f.plan[0], f.flown
            reqs.append(mp.request(origin, f.spec.goal, l_min(f.spec.start, f.spec.goal),
                                   flown))
        for f, head, c in zip(group, heads, mp.plan(belief.danger(), reqs), strict=True):
            f.plan = head + c.chosen.path
            f.replans += count

    replan(fl, 0.0, count=False)
    if any([bool(belief.observe(sense_block(f.spec.start, truth))) for f in fl]):
        replan(fl, 0.0)
    for f in fl:
        f.t_next = step_length(f.plan[0], f.plan[1]) * cell_m / f.spec.speed_mps
    while any(not (f.done or f.lost) for f in fl):
        active = [f for f in fl if not (f.done or f.lost)]
        now = min(f.t_next for f in active)
        learned = False
        moved = []
        for f in active:
            if f.t_next - now > SAME_INSTANT_S:
                continue
            moved.append(f)
            f.flown += step_length(f.plan[0], f.plan[1])
            f.plan = f.plan[1:]
            cell = f.plan[0]
            f.entered.append(cell)
            f.times.append(f.t_next)
            f.prior.append(float(belief.danger()[cell[1], cell[0]]))
            if config.lethal and rng.random() < p_truth[cell[1], cell[0]]:
                f.lost = True
                continue
            learned |= bool(belief.observe(sense_block(cell, truth)))
            f.done = cell == f.spec.goal
        if learned and any(not (f.done or f.lost) for f in fl):
            replan([f for f in fl if not (f.done or f.lost)], now)
        for f in moved:
            if not (f.done or f.lost):
                f.t_next += step_length(f.plan[0], f.plan[1]) * cell_m / f.spec.speed_mps
    return {f.spec.id: (f.entered, f.times, sum(f.prior), f.replans, f.done, f.lost)
            for f in fl}


def _flights(scenario: Scenario, config: RunConfig) -> dict[int, tuple[object, ...]]:
    r = simulate(scenario, config)
    return {u.id: (u.path, [t for t, _, _ in r.visits[u.id]], u.prior_danger_sum, u.replans,
                   u.arrived, u.lost) for u in r.uavs}


CONFIGS = [RunConfig(PlannerConfig(w=1.0)), RunConfig(PlannerConfig(w=0.5)),
           RunConfig(PlannerConfig(w=0.0)), RunConfig(PlannerConfig(bound=1.3, search="sweep")),
           RunConfig(PlannerConfig(bound=1.2, search="larac")),
           RunConfig(PlannerConfig(w=0.5), lethal=True, seed=4)]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("config", CONFIGS,
                         ids=lambda c: f"{c.label}-{c.planner.search}-{c.lethal}")
def test_random_habitats_same_flights_as_eager(seed: int, config: RunConfig) -> None:
    spec = GeneratorSpec(nx=22, ny=16, n_hostile=14, n_uavs=5,
                         layout=("rows", "clustered", "uniform")[seed],
                         fleet=("converge", "parallel", "random")[seed])
    sc = generate(spec, seed)
    assert _flights(sc, config) == eager(sc, config)


def test_paper_same_flights_as_eager() -> None:
    sc = load_scenario("paper")
    base = RunConfig.from_scenario(sc)
    cfg = dataclasses.replace(base, planner=dataclasses.replace(base.planner, w=0.5, bound=None))
    assert _flights(sc, cfg) == eager(sc, cfg)

