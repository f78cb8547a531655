"""The paper's mission, in process (docs/model.md#timing, docs/model.md#metrics).

UAVs fly their plans cell by cell at constant speed; on reaching a cell centre a UAV
senses the 3 x 3 block under it and, with perfect communication, every UAV learns it at
once. Whoever learns something new replans from where it is (or from the cell it is
flying to, when between two centres), within what is left of its time budget.

Events at one instant are handled in increasing UAV id; the replans they cause are made
once, after the last of them. This gives the same flights as replanning after each
event, since a plan is only acted on at the UAV's next cell centre, which comes later.

Replans of coming instants are searched on a second core while this one's is made
(`_Ahead`), on predicted flights: the UAVs in flight reach the cells they fly to, and
every UAV then keeps going straight on (a replan seldom turns a UAV: the cells it just
sensed are the safest ahead). What they will sense and whom it replans follows. When a
search made ahead answers an instant, the next one is searched here and the one after it
on the second core meanwhile. A search made ahead is used only if its instant, when it
comes, asks for exactly that search (same planner and requests, on the same belief, so the
same danger map, which the instant then takes instead of computing it): the same flights
as searching then. A wrong prediction costs the second core's time, never a
result.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mission_planner.errors import ScenarioError
from mission_planner.geodesy import georef_for, path_length_m
from mission_planner.habitat import (
    Belief,
    FloatMap,
    path_danger,
    sense_block,
    truth_danger,
    uniform_psi,
)
from mission_planner.planner_change import remaining_budget
from mission_planner.scenario import Cell, PlannerConfig, Scenario, UavSpec
from mission_planner.schedule import ChangeRecord, UavSchedule, planner_of, run_with
from mission_planner.search import SQRT2
from mission_planner.sensing import BlockSensor, ObservedCell, noise_rng
from mission_planner.sweep import PlanChoice, Planner, PlanRequest, l_min

log = logging.getLogger(__name__)

# Events this close (seconds) are one instant: the time of a UAV is its own sum of step
# durations, and sums of the same steps in another order can differ in the last bits.
SAME_INSTANT_S = 1e-9
MAX_HELD_MAPS = 3  # danger maps kept alive by deferred searches (memory on big grids)
AHEAD_MIN_CELLS = 1 << 16  # below this a search costs less than handing it to a thread
AHEAD_MAX_CELLS = 1 << 22  # searching ahead holds a second danger map and goal tree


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
        fields_ = {"w": None if p.bound is not None else p.fixed_w,
                   **{k: v for k, v in overrides.items() if v is not None}}
        planner = replace(p, **fields_)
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
    changes: list[ChangeRecord] = field(default_factory=list)  # the schedule, as adopted
    searched_ahead: int = 0  # replans answered by a search made ahead (not in the JSON)
    ahead_started: int = 0   # searches started ahead, used or not (not in the JSON)

    def mean(self) -> dict[str, float]:
        return fleet_mean(self.uavs)

    def to_json(self) -> dict[str, object]:
        p = self.config.planner
        return {"w": p.w, "bound": p.bound, "psi": self.psi, "criterion": p.criterion,
                "cost": p.cost, "search": p.search, "searches": self.searches,
                "lethal": self.config.lethal, "seed": self.config.seed,
                "uavs": [u.to_json() for u in self.uavs], "mean": self.mean(),
                "changes": [c.to_json() for c in self.changes]}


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
        return PlanRequest(origin, goal,
                           remaining_budget(self.config.planner.bound, trip_l_min, flown))

    def plan(self, danger: FloatMap, requests: list[PlanRequest]) -> list[PlanChoice]:
        p = self.config.planner
        return self.planner.choose(danger, requests, w=p.w, w_step=p.w_step,
                                   criterion=p.criterion, search=p.search)


def _plan_pairs(danger: FloatMap,
                pairs: list[tuple[MissionPlanner, PlanRequest]]) -> list[PlanChoice]:
    """Plans of (planner, request) pairs, one call per planner (their order kept)."""
    out: list[PlanChoice | None] = [None] * len(pairs)
    groups: dict[int, list[int]] = {}
    for k, (mp, _) in enumerate(pairs):
        groups.setdefault(id(mp), []).append(k)
    for ks in groups.values():
        choices = pairs[ks[0]][0].plan(danger, [pairs[k][1] for k in ks])
        for k, c in zip(ks, choices, strict=True):
            out[k] = c
    return [c for c in out if c is not None]


class _Ahead:
    """A replan searched ahead on a worker thread, on the belief it will see.

    The worker keeps its own belief (`_shadow`): the run's observations (`record`) and
    those forecast, so that its danger map is updated around the new cells instead of
    computed afresh; when a forecast did not come true its counts differ from the run's,
    and it starts again from the copy handed over. `take` hands the plans over only to the
    replan that asks for exactly that search: the same planners and requests, and a danger
    map equal to the one it was made on. A search made for a later instant (`at`) is kept
    until that instant.
    """

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None
        self._key: list[tuple[int, PlanRequest]] = []
        self._at: float | None = None
        self._job: Future[list[PlanChoice]] | None = None
        self._shadow: Belief | None = None  # touched by the worker only
        self._unsent: list[list[ObservedCell]] = []
        self.used = 0
        self.started = 0

    def record(self, block: list[ObservedCell]) -> None:
        """An observation applied to the run's belief."""
        self._unsent.append(block)

    @property
    def idle(self) -> bool:
        """No search is held: one may be started."""
        return self._job is None

    def start(self, seen: Belief, counts: tuple[int, int], forecast: list[list[ObservedCell]],
              pairs: list[tuple[MissionPlanner, PlanRequest]], at: float | None = None) -> None:
        """Search `pairs` on the run's belief (whose observed and occupied counts are
        `counts`) plus the `forecast` observations; `seen` is a copy of it with them. `at`:
        the instant it is for (None: the next one that asks)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="simulate-ahead")
        new, self._unsent = self._unsent, []

        def run() -> list[PlanChoice]:
            shadow = self._shadow
            if shadow is not None:
                for block in new:
                    shadow.observe(block)
            if shadow is None or (shadow.n_observed, shadow.n_occupied) != counts:
                shadow = seen  # it holds a forecast cell the run never saw (or a first run)
            for block in forecast:
                shadow.observe(block)
            self._shadow = shadow
            return _plan_pairs(shadow.danger(), pairs)

        self._key = [(id(mp), r) for mp, r in pairs]
        self._at = at
        self._job = self._pool.submit(run)
        self.started += 1

    def take(self, belief: Belief, pairs: list[tuple[MissionPlanner, PlanRequest]],
             now: float | None = None) -> list[PlanChoice] | None:
        """The plans of the search held, if it is exactly the one asked for at `now` (None:
        whatever instant it was for) on `belief`; one for a later instant stays held. When
        handed over, its danger map becomes `belief`'s (the same belief: the same map)."""
        if self._at is not None and now is not None and self._at - now > SAME_INSTANT_S:
            return None
        job, self._job = self._job, None
        if job is None or self._key != [(id(mp), r) for mp, r in pairs]:
            return None
        choices = job.result()
        # the worker is done with its belief until the next `start`: read it here
        if self._shadow is None or not belief.adopt_danger(self._shadow):
            return None
        self.used += 1
        return choices

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def block_sensors(scenario: Scenario, seed: int) -> dict[int, BlockSensor]:
    """Each UAV's 3 x 3 sensor, with the scenario's `[sensor]` noise seeded as the SITL's
    (run seed, system id = position in the fleet + 1): perfect when no rate is set."""
    return {u.id: BlockSensor(scenario, noise_rng(seed, i + 1))
            for i, u in enumerate(scenario.fleet.uavs)}


def simulate(scenario: Scenario, config: RunConfig,
             progress: Callable[[float, int, int], None] | None = None,
             max_events: int | None = None, ahead: bool | None = None) -> RunResult:
    """Fly the whole fleet in process; returns the Table 2 metrics per UAV.

    `ahead` searches the next instant's replan on a second core while this one's is made,
    whenever the plans in force already decide it (module docstring); the flights are the
    same either way. None: when the machine has two cores and the grid has between
    AHEAD_MIN_CELLS (smaller searches are cheaper than the hand-over; a campaign runs one
    simulation per core) and AHEAD_MAX_CELLS cells (it holds a second danger map and
    goal tree).
    """
    if scenario.comms is not None:  # a limited swarm link: docs/scenario.md, [comms]
        from mission_planner.comms_mission import simulate_with_comms

        if scenario.schedule:
            raise ScenarioError(f"{scenario.source}: planner.change: not supported with "
                                "[comms] yet (docs/scenario.md)")

        return simulate_with_comms(scenario, config, progress, max_events)
    import time

    t_wall = time.perf_counter()
    grid = scenario.grid
    belief = Belief.from_scenario(scenario)
    p_truth = truth_danger(scenario)
    mp = MissionPlanner(scenario, config)
    rng = np.random.default_rng(config.seed)
    sensors = block_sensors(scenario, config.seed)
    cell_m = grid.cell_size_m

    uavs = sorted((_Uav(spec=u, plan=[u.start], l_min=l_min(u.start, u.goal))
                   for u in scenario.fleet.uavs), key=lambda u: u.spec.id)
    for u in uavs:
        u.entered.append(u.spec.start)
        u.times.append(0.0)
    # the schedule of planner changes: each UAV's planner, one per distinct setting
    mps = {u.spec.id: mp for u in uavs}
    by_run = {config: mp}
    schedules = {u.spec.id: UavSchedule(u.spec.id, planner_of(config), scenario.schedule)
                 for u in uavs} if scenario.schedule else {}

    def adopt(u: _Uav, now: float, take_off: bool = False) -> bool:
        """The UAV reaches a cell centre: the changes due, True if its settings changed."""
        sch = schedules.get(u.spec.id)
        if sch is None or not sch.pending or not sch.reach(now, u.pos, take_off):
            return False
        run = run_with(config, sch.config)
        if run not in by_run:
            by_run[run] = MissionPlanner(scenario, run)
        mps[u.spec.id] = by_run[run]
        return True

    def plan_all(danger: FloatMap, items: list[tuple[_Uav, PlanRequest]]) -> list[PlanChoice]:
        """Plans of (UAV, request) pairs, one call per planner (their order kept)."""
        return _plan_pairs(danger, [(mps[u.spec.id], r) for u, r in items])

    if ahead is None:
        ahead = (AHEAD_MIN_CELLS <= grid.n_cells <= AHEAD_MAX_CELLS
                 and (os.cpu_count() or 1) > 1)
    # a forecast reads the truth as the sensors do: only when they have no noise
    truth = next(iter(sensors.values())).truth if sensors else None
    exact_read = all(s.fp <= 0.0 and s.fn <= 0.0 for s in sensors.values())
    early = _Ahead() if ahead and exact_read else None

    def search_ahead(now: float, undecided: set[int], skip: int = 0) -> None:
        """Start the replan of a coming instant on predicted flights: a UAV reaches the
        cell it flies to (or, at a centre now and in `undecided`, whose replan is being
        made, the cell straight on from its last step), then keeps going straight on, cell
        after cell (a replan seldom turns a UAV: the cells it just sensed are the safest
        ahead). skip = 0: the next instant that learns something; 1: the one after (the
        next is searched here meanwhile). A wrong prediction only costs the second core's
        time: `take` finds other requests or another danger map and the search is unused."""
        assert early is not None and truth is not None
        nx, ny = grid.nx, grid.ny

        def straight_on(a: Cell, b: Cell) -> Cell | None:
            c = (2 * b[0] - a[0], 2 * b[1] - a[1])
            return c if 0 <= c[0] < nx and 0 <= c[1] < ny else None

        # id: (arrival time, cell, the cell before it, flown on arrival)
        ahead_of: dict[int, tuple[float, Cell, Cell, float]] = {}
        for u in uavs:
            if not u.active or len(u.plan) < 2:
                continue
            here, t = u.plan[0], u.t_next
            nxt: Cell | None = u.plan[1]
            at_centre = t - now <= SAME_INSTANT_S
            if at_centre and u.spec.id in undecided and len(u.entered) > 1:
                nxt = straight_on(u.entered[-2], here)
            if nxt is None:
                continue
            if at_centre:
                t += step_length(here, nxt) * cell_m / u.spec.speed_mps
            ahead_of[u.spec.id] = (t, nxt, here, u.flown + step_length(here, nxt))
        seen = belief.copy()
        forecast: list[list[ObservedCell]] = []
        for _ in range(2 * len(uavs) + 2):  # instants that learn nothing are passed over
            if not ahead_of:
                return
            t1 = min(v[0] for v in ahead_of.values())
            learned = False
            pairs: list[tuple[MissionPlanner, PlanRequest]] = []
            for u in uavs:
                if u.spec.id not in ahead_of or ahead_of[u.spec.id][0] - t1 > SAME_INSTANT_S:
                    continue
                t_u, cell, before, flown = ahead_of.pop(u.spec.id)
                forecast.append(sense_block(cell, truth))
                learned |= bool(seen.observe(forecast[-1]))
                if cell == u.spec.goal:
                    continue
                mpu = mps[u.spec.id]
                pairs.append((mpu, mpu.request(cell, u.spec.goal, u.l_min, flown)))
                on = straight_on(before, cell)
                if on is not None:
                    step = step_length(cell, on)
                    ahead_of[u.spec.id] = (t_u + step * cell_m / u.spec.speed_mps, on, cell,
                                           flown + step)
            if not learned:
                continue
            if skip == 0:
                if pairs:
                    early.start(seen, (belief.n_observed, belief.n_occupied), forecast, pairs,
                                at=t1)
                return
            skip -= 1

    def replan(group: list[_Uav], now: float, count: bool = True) -> None:
        # A UAV between two centres acts on its new plan only at the next centre, and any
        # later learning replaces that plan first: its search waits until it arrives
        # (`settle`), on the danger map of this instant. Same flights, fewer searches.
        due: list[tuple[_Uav, PlanRequest]] = []
        deferred: list[tuple[_Uav, PlanRequest]] = []
        for u in group:
            if len(u.plan) > 1 and u.t_next - now > SAME_INSTANT_S:  # between two centres
                origin, flown = u.plan[1], u.flown + step_length(u.plan[0], u.plan[1])
                deferred.append((u, mps[u.spec.id].request(origin, u.spec.goal, u.l_min,
                                                           flown)))
            else:
                due.append((u, mps[u.spec.id].request(u.plan[0], u.spec.goal, u.l_min,
                                                      u.flown)))
            if count:
                u.replans += 1
        pairs = [(mps[u.spec.id], r) for u, r in due]
        # a search made ahead for this instant also brings its danger map
        choices = early.take(belief, pairs, now) if early is not None and due else None
        danger = belief.danger()
        for u, r in deferred:
            u.pending = (danger, r)
        for u, _ in due:
            u.pending = None
        # each deferred search holds its danger map: past a few maps, search the oldest now
        held = {id(u.pending[0]) for u in group if u.pending is not None}
        if len(held) > MAX_HELD_MAPS:
            settle([u for u in group if u.pending is not None and u.pending[0] is not danger])
        if due:
            taken = choices is not None
            if choices is None:
                if early is not None and early.idle:  # on the second core meanwhile
                    search_ahead(now, {u.spec.id for u, _ in due})
                choices = _plan_pairs(danger, pairs)
            for (u, _), choice in zip(due, choices, strict=True):
                u.plan = choice.chosen.path
                u.searches += choice.searches
            if taken and early is not None and early.idle:
                # this instant cost nothing here: the next is searched here when it comes,
                # the one after it on the second core meanwhile
                search_ahead(now, set(), skip=1)

    def settle(group: list[_Uav]) -> None:
        """Make the deferred searches of `group` (one per danger map): before its arrival
        at the origin (the plan keeps its last centre) or after it."""
        waiting = [u for u in group if u.pending is not None]
        by_map: dict[int, list[_Uav]] = {}
        for u in waiting:
            assert u.pending is not None
            by_map.setdefault(id(u.pending[0]), []).append(u)
        for us in by_map.values():
            assert us[0].pending is not None
            danger = us[0].pending[0]
            reqs = [(u, u.pending[1]) for u in us if u.pending is not None]
            for u, choice in zip(us, plan_all(danger, reqs), strict=True):
                head = [] if u.plan[0] == choice.chosen.path[0] else [u.plan[0]]
                u.plan = head + choice.chosen.path
                u.searches += choice.searches
                u.pending = None

    try:
        for u in uavs:
            adopt(u, 0.0, take_off=True)
        replan(uavs, 0.0, count=False)
        initial = {u.spec.id: list(u.plan) for u in uavs}

        # take-off: every UAV senses its start block at t = 0
        learned = False
        for u in uavs:
            block = sensors[u.spec.id].read(u.spec.start)
            u.sensed.append(tuple(block))
            learned |= bool(belief.observe(block))
            if early is not None:
                early.record(block)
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
            arriving = [u for u in active if u.t_next - now <= SAME_INSTANT_S]
            for u in active:
                if u.t_next - now > SAME_INSTANT_S:
                    continue
                events += 1
                cell = u.enter_next()
                u.prior.append(belief.danger_at(cell))
                if config.lethal and u.shot_down(rng, p_truth, now):
                    continue
                block = sensors[u.spec.id].read(cell)
                u.sensed.append(tuple(block))
                learned |= bool(belief.observe(block))
                if early is not None:
                    early.record(block)
                if cell == u.spec.goal:
                    u.arrived = True
            changed = {u.spec.id for u in active
                       if u.active and u.arrived_now and adopt(u, u.t_next)}
            if events > limit:
                raise RuntimeError(f"simulation did not finish within {limit} cell steps")
            if learned or changed:
                group = [u for u in uavs if u.active and (learned or u.spec.id in changed)]
                if group:
                    replan(group, now)  # replaces the deferred searches of those arriving
            # the deferred searches still wanted: arrivals with nothing learned now (a search
            # replaced by this instant's replan, or of a UAV shot down, is never made)
            for u in arriving:
                if not u.active:
                    u.pending = None
            settle([u for u in arriving if u.active])
            for u in uavs:
                if u.active and u.arrived_now:
                    u.t_next = (u.t_next + step_length(u.plan[0], u.plan[1]) * cell_m
                                / u.spec.speed_mps)
                u.arrived_now = False
            if progress is not None:
                progress(now, sum(not u.active for u in uavs), len(uavs))
    finally:
        if early is not None:
            early.close()

    final = belief.danger()
    results = [flight_result(scenario, u.spec.id, u.entered, float(sum(u.prior)), final,
                             p_truth, arrived=u.arrived, lost=u.lost, replans=u.replans)
               for u in uavs]
    visits = {u.spec.id: list(zip(u.times, u.entered, u.sensed, strict=True)) for u in uavs}
    return RunResult(config=config, psi=mp.psi, uavs=results, final_belief=belief,
                     initial_paths=initial, duration_s=time.perf_counter() - t_wall,
                     events=events, visits=visits, searches=sum(u.searches for u in uavs),
                     changes=sorted((r for sch in schedules.values() for r in sch.records),
                                    key=lambda r: (r.applied_s, r.uav)),
                     searched_ahead=early.used if early is not None else 0,
                     ahead_started=early.started if early is not None else 0)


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
