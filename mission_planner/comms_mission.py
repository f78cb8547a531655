"""The in-process mission over a limited swarm link (a scenario with a `[comms]` table).

The same flights as `simulate.simulate` (docs/model.md, section 7), except that each UAV keeps
its own belief: its own sensing enters it at once, the others' only when the link model
of `comms.py` delivers them. A UAV replans when its own belief changes. Events at one
instant: cell arrivals in increasing UAV id, then the deliveries due, in the order they
were sent; the replans they cause are made once, after the last of them. With infinite
range, no latency and no loss this is exactly the perfect-communication run.
"""

from __future__ import annotations

import heapq
import logging
import time
from collections.abc import Callable

import numpy as np

from mission_planner.comms import CommsLink, Position
from mission_planner.habitat import Belief, truth_danger
from mission_planner.scenario import Cell, Scenario
from mission_planner.simulate import (
    SAME_INSTANT_S,
    MissionPlanner,
    RunConfig,
    RunResult,
    _Uav,
    block_sensors,
    flight_result,
    step_length,
)
from mission_planner.sweep import PlanRequest, l_min

__all__ = ["simulate_with_comms"]

log = logging.getLogger(__name__)

Block = tuple[tuple[Cell, bool], ...]


class _Mission:
    """Books of one run: UAVs, their beliefs, and the messages in flight."""

    def __init__(self, scenario: Scenario, config: RunConfig) -> None:
        assert scenario.comms is not None
        self.scenario = scenario
        self.config = config
        self.cell_m = scenario.grid.cell_size_m
        self.mp = MissionPlanner(scenario, config)
        self.link = CommsLink(scenario.comms, config.seed)
        self.uavs = sorted((_Uav(spec=u, plan=[u.start], l_min=l_min(u.start, u.goal))
                            for u in scenario.fleet.uavs), key=lambda u: u.spec.id)
        self.by_id = {u.spec.id: u for u in self.uavs}
        self.beliefs = {u.spec.id: Belief.from_scenario(scenario) for u in self.uavs}
        self.sensors = block_sensors(scenario, config.seed)
        self.dirty: set[int] = set()
        # (time, order, receiver, sender, retry, message, attempt, block): a delivery (or,
        # retry=True, a new try)
        self.queue: list[tuple[float, int, int, int, bool, int, int, Block]] = []
        self._order = 0

    # ------------------------------------------------------------------ the link
    def position(self, u: _Uav, now: float) -> Position:
        """Metres in the grid frame, on the edge being flown (a UAV that reaches a centre
        at this instant is there, whether or not its arrival was handled yet)."""
        (x0, y0) = u.plan[0]
        if (u.active and len(u.plan) > 1 and not u.arrived_now and u.times
                and u.t_next > u.times[-1] and u.t_next - now <= SAME_INSTANT_S):
            (cx, cy) = u.plan[1]
            return ((cx + 0.5) * self.cell_m, (cy + 0.5) * self.cell_m)
        if u.active and len(u.plan) > 1 and u.t_next - now > SAME_INSTANT_S and u.times:
            (x1, y1) = u.plan[1]
            t0 = u.times[-1]
            f = min(max((now - t0) / (u.t_next - t0), 0.0), 1.0) if u.t_next > t0 else 0.0
            x, y = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
        else:
            x, y = float(x0), float(y0)
        return ((x + 0.5) * self.cell_m, (y + 0.5) * self.cell_m)

    def _positions(self, now: float) -> dict[int, Position]:
        # lost UAVs are out of the swarm; finished ones still relay (as the daemon's do)
        return {u.spec.id: self.position(u, now) for u in self.uavs if not u.lost}

    def broadcast(self, now: float, sender: int, message: int, block: Block,
                  receivers: list[int] | None = None, attempt: int = 0) -> None:
        """Send the sender's `message`-th report (try number `attempt`)."""
        if receivers is None:
            receivers = [u.spec.id for u in self.uavs if u.active and u.spec.id != sender]
        if not receivers:
            return
        for a in self.link.send(now, sender, receivers, self._positions(now), message,
                                attempt):
            if a.delivered and a.arrival_s - now <= SAME_INSTANT_S:
                self.receive(a.receiver, block)
            elif a.delivered:
                self._push(a.arrival_s, a.receiver, sender, False, message, attempt, block)
            else:
                again = self.link.retry_at(now)
                if again is not None:
                    self._push(again, a.receiver, sender, True, message, attempt + 1, block)

    def _push(self, t: float, receiver: int, sender: int, retry: bool, message: int,
              attempt: int, block: Block) -> None:
        self._order += 1
        heapq.heappush(self.queue, (t, self._order, receiver, sender, retry, message, attempt,
                                    block))

    def receive(self, uav_id: int, block: Block) -> None:
        if self.by_id[uav_id].active and self.beliefs[uav_id].observe(block):
            self.dirty.add(uav_id)

    def next_message_s(self) -> float:
        return self.queue[0][0] if self.queue else np.inf

    def deliver_due(self, now: float) -> None:
        while self.queue and self.queue[0][0] - now <= SAME_INSTANT_S:
            _, _, receiver, sender, retry, message, attempt, block = heapq.heappop(self.queue)
            if not self.by_id[receiver].active:
                continue
            if retry:
                self.broadcast(now, sender, message, block, [receiver], attempt)
            else:
                self.receive(receiver, block)

    # ------------------------------------------------------------------ flying
    def sense(self, u: _Uav, cell: Cell, now: float) -> None:
        block = tuple(self.sensors[u.spec.id].read(cell))
        u.sensed.append(block)
        if self.beliefs[u.spec.id].observe(block):
            self.dirty.add(u.spec.id)
        self.broadcast(now, u.spec.id, len(u.sensed) - 1, block)

    def replan(self, group: list[_Uav], now: float, count: bool = True) -> None:
        """Plan each UAV on its own belief; UAVs that believe the same plan together."""
        by_state: dict[bytes, list[_Uav]] = {}
        for u in group:
            by_state.setdefault(self.beliefs[u.spec.id].state.tobytes(), []).append(u)
        for members in by_state.values():
            reqs: list[PlanRequest] = []
            heads: list[list[Cell]] = []
            for u in members:
                if len(u.plan) > 1 and u.t_next - now > SAME_INSTANT_S:  # between centres
                    origin, flown = u.plan[1], u.flown + step_length(u.plan[0], u.plan[1])
                    heads.append([u.plan[0]])
                else:
                    origin, flown = u.plan[0], u.flown
                    heads.append([])
                reqs.append(self.mp.request(origin, u.spec.goal, u.l_min, flown))
            danger = self.beliefs[members[0].spec.id].danger()
            for u, head, choice in zip(members, heads, self.mp.plan(danger, reqs), strict=True):
                u.plan = head + choice.chosen.path
                if count:
                    u.replans += 1

    def replan_dirty(self, now: float) -> None:
        group = [u for u in self.uavs if u.active and u.spec.id in self.dirty]
        self.dirty.clear()
        if group:
            self.replan(group, now)

    def step_s(self, u: _Uav) -> float:
        return step_length(u.plan[0], u.plan[1]) * self.cell_m / u.spec.speed_mps

    def final_belief(self) -> Belief:
        """Everything any UAV learned: the knowledge at the end of the run (section 8)."""
        union = Belief.from_scenario(self.scenario)
        for b in self.beliefs.values():
            union.observe(b.observed_cells())
        return union


def simulate_with_comms(scenario: Scenario, config: RunConfig,
                        progress: Callable[[float, int, int], None] | None = None,
                        max_events: int | None = None) -> RunResult:
    """Fly the fleet over the scenario's link model; the metrics of `simulate.simulate`.

    Parameters
    ----------
    scenario : a scenario whose `comms` is set
    config : the run's planner settings and seed (lethal draws and link draws)
    progress : called after each instant with (time, UAVs done, UAVs)
    max_events : cell steps after which the run is abandoned

    Returns
    -------
    RunResult
        per-UAV Table 2 metrics; `final_belief` is the union of the UAVs' beliefs.

    Raises
    ------
    RuntimeError
        if the run does not finish within `max_events` cell steps.
    """
    t_wall = time.perf_counter()
    m = _Mission(scenario, config)
    p_truth = truth_danger(scenario)
    rng = np.random.default_rng(config.seed)
    uavs = m.uavs
    for u in uavs:
        u.entered.append(u.spec.start)
        u.times.append(0.0)

    m.replan(uavs, 0.0, count=False)
    initial = {u.spec.id: list(u.plan) for u in uavs}
    for u in uavs:  # take-off: every UAV senses its start block at t = 0
        m.sense(u, u.spec.start, 0.0)
    m.deliver_due(0.0)
    m.replan_dirty(0.0)
    for u in uavs:
        u.t_next = m.step_s(u)

    events = 0
    limit = max_events or 200 * scenario.grid.n_cells * len(uavs)
    while True:
        active = [u for u in uavs if u.active]
        if not active:
            break
        t_fly = min(u.t_next for u in active)
        now = min(t_fly, m.next_message_s())
        for u in active:
            if u.t_next - now > SAME_INSTANT_S:
                continue
            events += 1
            cell = u.enter_next()
            u.prior.append(float(m.beliefs[u.spec.id].danger()[cell[1], cell[0]]))
            if config.lethal and u.shot_down(rng, p_truth, now):
                continue
            m.sense(u, cell, now)
            if cell == u.spec.goal:
                u.arrived = True
        if events > limit:
            raise RuntimeError(f"simulation did not finish within {limit} cell steps")
        m.deliver_due(now)
        m.replan_dirty(now)
        for u in uavs:
            if u.active and u.arrived_now:
                u.t_next = u.t_next + m.step_s(u)
            u.arrived_now = False
        if progress is not None:
            progress(now, sum(not u.active for u in uavs), len(uavs))

    final_belief = m.final_belief()
    final = final_belief.danger()
    results = [flight_result(scenario, u.spec.id, u.entered, float(sum(u.prior)), final,
                             p_truth, arrived=u.arrived, lost=u.lost, replans=u.replans)
               for u in uavs]
    visits = {u.spec.id: list(zip(u.times, u.entered, u.sensed, strict=True)) for u in uavs}
    return RunResult(config=config, psi=m.mp.psi, uavs=results, final_belief=final_belief,
                     initial_paths=initial, duration_s=time.perf_counter() - t_wall,
                     events=events, visits=visits)
