"""The paper's mission, in process (docs/model.md#timing, docs/model.md#metrics).

UAVs fly their plans cell by cell at constant speed; on reaching a cell centre a UAV
senses the 3 x 3 block under it and, with perfect communication, every UAV learns it at
once. Whoever learns something new replans from where it is (or from the cell it is
flying to, when between two centres), within what is left of its time budget.

Events at one instant are handled in increasing UAV id; the replans they cause are made
once, after the last of them. This gives the same flights as replanning after each
event, since a plan is only acted on at the UAV's next cell centre, which comes later.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mission_planner.geodesy import georef_for, path_length_m
from mission_planner.habitat import (
    Belief,
    FloatMap,
    path_danger,
    sense_block,
    truth_danger,
    truth_occupancy,
    uniform_psi,
)
from mission_planner.scenario import Cell, PlannerConfig, Scenario, UavSpec
from mission_planner.search import SQRT2
from mission_planner.sweep import PlanChoice, Planner, PlanRequest, budget_for, l_min

log = logging.getLogger(__name__)

# Events this close (seconds) are one instant: the time of a UAV is its own sum of step
# durations, and sums of the same steps in another order can differ in the last bits.
SAME_INSTANT_S = 1e-9
MAX_HELD_MAPS = 3  # danger maps kept alive by deferred searches (memory on big grids)


@dataclass(frozen=True)
class RunConfig:
    """One run: the planner settings (a fixed w, or a bound and the w sweep), and whether
    UAVs can be shot down, with which seed."""

    planner: PlannerConfig = PlannerConfig()
    lethal: bool = False
    seed: int = 0

    @property
    def label(self) -> str:
        p = self.planner
        return f"bound {p.bound:g}" if p.bound is not None else f"w={p.fixed_w:g}"

    @classmethod
    def from_scenario(cls, scenario: Scenario, lethal: bool = False, seed: int = 0,
                      **overrides: Any) -> RunConfig:
        """The scenario's [planner] with `overrides` (PlannerConfig fields; None: keep)."""
        p = scenario.planner
        fields_ = {k: v for k, v in overrides.items() if v is not None}
        planner = replace(p, w=None if p.bound is not None else p.fixed_w, **fields_)
        return cls(planner=planner, lethal=bool(lethal), seed=seed)


@dataclass
class UavResult:
    id: int
    arrived: bool
    lost: bool
    path: list[Cell]
    distance_cells: float
    distance_m: float
    prior_danger_sum: float
    posterior_danger_sum: float
    time_ratio: float
    safety_final: float
    safety_truth: float
    replans: int

    def to_json(self) -> dict[str, object]:
        d = dict(self.__dict__)
        d["path"] = [list(c) for c in self.path]
        return d


@dataclass
class RunResult:
    config: RunConfig
    psi: float
    uavs: list[UavResult]
    final_belief: Belief
    initial_paths: dict[int, list[Cell]]
    duration_s: float
    events: int
    visits: dict[int, list[tuple[float, Cell, tuple[tuple[Cell, bool], ...]]]] = field(
        default_factory=dict)
    searches: int = 0  # goal-tree searches made by all the replans of the run

    def mean(self) -> dict[str, float]:
        return fleet_mean(self.uavs)

    def to_json(self) -> dict[str, object]:
        p = self.config.planner
        return {"w": p.w, "bound": p.bound, "psi": self.psi, "criterion": p.criterion,
                "cost": p.cost, "search": p.search, "searches": self.searches,
                "lethal": self.config.lethal, "seed": self.config.seed,
                "uavs": [u.to_json() for u in self.uavs], "mean": self.mean()}


def step_length(a: Cell, b: Cell) -> float:
    return SQRT2 if (a[0] != b[0] and a[1] != b[1]) else 1.0


@dataclass
class _Uav:
    spec: UavSpec
    plan: list[Cell]           # plan[0] is the last cell centre reached
    l_min: float
    flown: float = 0.0
    t_next: float = 0.0        # arrival time at plan[1] (0: at the start, not yet left)
    entered: list[Cell] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    sensed: list[tuple[tuple[Cell, bool], ...]] = field(default_factory=list)
    prior: list[float] = field(default_factory=list)
    arrived: bool = False
    lost: bool = False
    replans: int = 0
    searches: int = 0
    arrived_now: bool = False
    pending: tuple[FloatMap, PlanRequest] | None = None  # a search deferred to the next centre

    @property
    def active(self) -> bool:
        return not (self.arrived or self.lost)

    @property
    def pos(self) -> Cell:
        return self.plan[0]

    def enter_next(self) -> Cell:
        """Arrive at the next cell centre of the plan and record the entry (its prior danger
        is the caller's: one shared belief, or this UAV's own)."""
        self.arrived_now = True
        self.flown += step_length(self.plan[0], self.plan[1])
        self.plan = self.plan[1:]
        cell = self.pos
        self.entered.append(cell)
        self.times.append(self.t_next)
        return cell

    def shot_down(self, rng: np.random.Generator, p_truth: FloatMap, now: float) -> bool:
        """Lethal mode on entering the current cell (docs/model.md#lethal-mode): one draw."""
        cell = self.pos
        if rng.random() >= p_truth[cell[1], cell[0]]:
            return False
        self.lost = True
        self.sensed.append(())
        log.info("t=%.1f s: UAV %d shot down over %s", now, self.spec.id, cell)
        return True


class MissionPlanner:
    """Plans for UAVs from a belief: the step shared by simulate, plan and the daemon."""

    def __init__(self, scenario: Scenario, config: RunConfig) -> None:
        self.scenario = scenario
        self.config = config
        p = config.planner
        self.psi = p.psi if p.psi is not None else uniform_psi(scenario.grid, scenario.threat)
        self.planner = Planner(self.psi, p.cost)

    def request(self, origin: Cell, goal: Cell, trip_l_min: float, flown: float) -> PlanRequest:
        bound = self.config.planner.bound
        budget = budget_for(bound, trip_l_min, flown) if bound is not None else None
        return PlanRequest(origin, goal, budget)

    def plan(self, danger: FloatMap, requests: list[PlanRequest]) -> list[PlanChoice]:
        p = self.config.planner
        return self.planner.choose(danger, requests, w=p.w, w_step=p.w_step,
                                   criterion=p.criterion, search=p.search)


def simulate(scenario: Scenario, config: RunConfig,
             progress: Callable[[float, int, int], None] | None = None,
             max_events: int | None = None) -> RunResult:
    """Fly the whole fleet in process; returns the Table 2 metrics per UAV."""
    if scenario.comms is not None:  # a limited swarm link: docs/scenario.md, [comms]
        from mission_planner.comms_mission import simulate_with_comms

        return simulate_with_comms(scenario, config, progress, max_events)
    import time

    t_wall = time.perf_counter()
    grid = scenario.grid
    belief = Belief.from_scenario(scenario)
    truth = truth_occupancy(grid, scenario.threat)
    p_truth = truth_danger(scenario)
    mp = MissionPlanner(scenario, config)
    rng = np.random.default_rng(config.seed)
    cell_m = grid.cell_size_m

    uavs = sorted((_Uav(spec=u, plan=[u.start], l_min=l_min(u.start, u.goal))
                   for u in scenario.fleet.uavs), key=lambda u: u.spec.id)
    for u in uavs:
        u.entered.append(u.spec.start)
        u.times.append(0.0)

    def replan(group: list[_Uav], now: float, count: bool = True) -> None:
        # A UAV between two centres acts on its new plan only at the next centre, and any
        # later learning replaces that plan first: its search waits until it arrives
        # (`settle`), on the danger map of this instant. Same flights, fewer searches.
        danger = belief.danger()
        due: list[tuple[_Uav, PlanRequest]] = []
        for u in group:
            if len(u.plan) > 1 and u.t_next - now > SAME_INSTANT_S:  # between two centres
                origin, flown = u.plan[1], u.flown + step_length(u.plan[0], u.plan[1])
                u.pending = (danger, mp.request(origin, u.spec.goal, u.l_min, flown))
            else:
                u.pending = None
                due.append((u, mp.request(u.plan[0], u.spec.goal, u.l_min, u.flown)))
            if count:
                u.replans += 1
        # each deferred search holds its danger map: past a few maps, search the oldest now
        held = {id(u.pending[0]) for u in group if u.pending is not None}
        if len(held) > MAX_HELD_MAPS:
            settle([u for u in group if u.pending is not None and u.pending[0] is not danger])
        if due:
            for (u, _), choice in zip(due, mp.plan(danger, [r for _, r in due]), strict=True):
                u.plan = choice.chosen.path
                u.searches += choice.searches

    def settle(group: list[_Uav]) -> None:
        """Make the deferred searches of UAVs reaching a centre now (one per danger map)."""
        waiting = [u for u in group if u.pending is not None]
        by_map: dict[int, list[_Uav]] = {}
        for u in waiting:
            assert u.pending is not None
            by_map.setdefault(id(u.pending[0]), []).append(u)
        for us in by_map.values():
            assert us[0].pending is not None
            danger = us[0].pending[0]
            reqs = [u.pending[1] for u in us if u.pending is not None]
            for u, choice in zip(us, mp.plan(danger, reqs), strict=True):
                u.plan = [u.plan[0], *choice.chosen.path]
                u.searches += choice.searches
                u.pending = None

    replan(uavs, 0.0, count=False)
    initial = {u.spec.id: list(u.plan) for u in uavs}

    # take-off: every UAV senses its start block at t = 0
    learned = False
    for u in uavs:
        block = sense_block(u.spec.start, truth)
        u.sensed.append(tuple(block))
        learned |= bool(belief.observe(block))
    if learned:
        replan(uavs, 0.0)
    for u in uavs:
        u.t_next = step_length(u.plan[0], u.plan[1]) * cell_m / u.spec.speed_mps

    events = 0
    limit = max_events or 200 * grid.n_cells * len(uavs)
    now = 0.0
    while True:
        active = [u for u in uavs if u.active]
        if not active:
            break
        now = min(u.t_next for u in active)
        learned = False
        settle([u for u in active if u.t_next - now <= SAME_INSTANT_S])
        for u in active:
            if u.t_next - now > SAME_INSTANT_S:
                continue
            events += 1
            cell = u.enter_next()
            u.prior.append(belief.danger_at(cell))
            if config.lethal and u.shot_down(rng, p_truth, now):
                continue
            block = sense_block(cell, truth)
            u.sensed.append(tuple(block))
            learned |= bool(belief.observe(block))
            if cell == u.spec.goal:
                u.arrived = True
        if events > limit:
            raise RuntimeError(f"simulation did not finish within {limit} cell steps")
        if learned:
            group = [u for u in uavs if u.active]
            if group:
                replan(group, now)
        for u in uavs:
            if u.active and u.arrived_now:
                u.t_next = u.t_next + step_length(u.plan[0], u.plan[1]) * cell_m / u.spec.speed_mps
            u.arrived_now = False
        if progress is not None:
            progress(now, sum(not u.active for u in uavs), len(uavs))

    final = belief.danger()
    results = [flight_result(scenario, u.spec.id, u.entered, float(sum(u.prior)), final,
                             p_truth, arrived=u.arrived, lost=u.lost, replans=u.replans)
               for u in uavs]
    visits = {u.spec.id: list(zip(u.times, u.entered, u.sensed, strict=True)) for u in uavs}
    return RunResult(config=config, psi=mp.psi, uavs=results, final_belief=belief,
                     initial_paths=initial, duration_s=time.perf_counter() - t_wall,
                     events=events, visits=visits, searches=sum(u.searches for u in uavs))


def flight_result(scenario: Scenario, uav_id: int, cells: list[Cell], prior_sum: float,
                  final: FloatMap, p_truth: FloatMap, *, arrived: bool, lost: bool,
                  replans: int) -> UavResult:
    """One UAV's Table 2 row from the cells it entered (docs/model.md#metrics)."""
    spec = scenario.uav(uav_id)
    flown = sum(step_length(a, b) for a, b in zip(cells, cells[1:], strict=False))
    post, s_final = path_danger(final, cells)
    _, s_truth = path_danger(p_truth, cells)
    return UavResult(
        id=uav_id, arrived=arrived, lost=lost, path=list(cells), distance_cells=flown,
        distance_m=path_length_m(georef_for(scenario.grid), cells), prior_danger_sum=prior_sum,
        posterior_danger_sum=post, time_ratio=flown / l_min(spec.start, spec.goal),
        safety_final=s_final, safety_truth=s_truth, replans=replans)


def fleet_mean(uavs: list[UavResult]) -> dict[str, float]:
    """Fleet averages of the Table 2 columns, plus arrival and loss counts."""
    keys = ("prior_danger_sum", "posterior_danger_sum", "distance_cells", "distance_m",
            "time_ratio", "safety_final", "safety_truth", "replans")
    out: dict[str, float] = {k: float(np.mean([getattr(u, k) for u in uavs])) for k in keys}
    out["arrived"] = float(sum(u.arrived for u in uavs))
    out["lost"] = float(sum(u.lost for u in uavs))
    return out
