"""What one agent knows: its belief, the observations it holds, the cells its vehicle
visited, and the durable state log (`--state`) that brings all of it back after a restart.

Socket-free: the agent feeds it observations (own or shared) and relays what it returns.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

from mavlink_bridge.observations import Observation
from mavplan.daemon.store import ObservationStore, StateLog, obs_from_record, obs_record
from mavplan.daemon.tracker import PlanTracker
from mission_planner.habitat import Belief
from mission_planner.metrics import Flight, Visit, block_centre
from mission_planner.scenario import Cell, Scenario

log = logging.getLogger(__name__)


class Knowledge:
    """Belief, observations and visits of one agent, kept durably when a state path is
    given.

    Parameters
    ----------
    scenario : Scenario
        The habitat (grid and prior belief).
    agent_id : int
        This agent's observer id.
    flight : Flight
        Where the visits go (the agent's report).
    tracker : PlanTracker
        Where the vehicle is along its plan; own reports advance it.
    state_path : Path, optional
        The state log: replayed now if it exists, appended to from now on.
    """

    def __init__(self, scenario: Scenario, agent_id: int, flight: Flight,
                 tracker: PlanTracker, state_path: Path | None = None) -> None:
        self.scenario = scenario
        self.agent_id = agent_id
        self.flight = flight
        self.tracker = tracker
        self.belief = Belief.from_scenario(scenario)
        self.store = ObservationStore()
        self.resumed = False
        # a belief change not planned for yet: set by learn, taken by the replanning
        self.dirty = False
        self.dirty_since = 0.0
        self.dirty_trigger = ""
        self.statelog: StateLog | None = None
        if state_path is not None:
            self.restore(StateLog.replay(state_path))
            self.statelog = StateLog(state_path)

    @property
    def first_seq(self) -> int:
        """The next sequence number for this agent's own observations."""
        return max((o.seq + 1 for o in self.store if o.observer == self.agent_id), default=0)

    def restore(self, records: list[dict[str, Any]]) -> None:
        """Apply the records of a state log (observations, visits, the last plan)."""
        plan: list[Cell] | None = None
        flown: float | None = None
        for rec in records:
            kind = rec.get("r")
            if kind == "obs":
                obs = obs_from_record(rec)
                if self.store.add(obs):
                    self.belief.observe(obs.cells)
            elif kind == "visit":
                cell = (int(rec["c"][0]), int(rec["c"][1]))
                sensed = tuple(((int(x), int(y)), bool(o)) for x, y, o in rec.get("s", []))
                self.flight.visits.append(Visit(float(rec["t"]), cell, sensed))
            elif kind == "plan":
                plan = [(int(x), int(y)) for x, y in rec["p"]]
                flown = float(rec["f"])
        if records:
            self.resumed = True
            visits = self.flight.visits
            self.tracker.resume([v.cell for v in visits], plan, flown)
            log.info("uav %d resumed from the state log: %d observations, %d visits",
                     self.flight.uav_id, self.store.total, len(visits))

    def persist(self, record: dict[str, Any]) -> None:
        if self.statelog is not None:
            self.statelog.append(record)

    def record_plan(self) -> None:
        """Log the tracker's plan durably (a restart flies on from it)."""
        self.persist({"r": "plan", "p": [list(c) for c in self.tracker.plan],
                      "f": self.tracker.flown})

    def learn(self, obs: Observation, source: str) -> Observation | None:
        """Store, log (durably) and apply; returns obs if it was not held before."""
        if not self.store.add(obs):
            return None
        self.persist(obs_record(obs))
        if self.belief.observe(obs.cells) and not self.dirty:
            self.dirty = True
            self.dirty_since = time.monotonic()
            self.dirty_trigger = f"{source} obs {obs.observer}:{obs.seq}"
        return obs

    def own_report(self, obs: Observation) -> Observation | None:
        """A report of this agent's own sensor: learn it and record the visit of its
        block's centre. Returns obs if it is new (then the swarm gets it)."""
        centre = block_centre([c for c, _ in obs.cells], self.scenario.grid)
        new = self.learn(obs, "own")
        if centre is not None and new is not None:
            visits = self.flight.visits
            if not visits or visits[-1].cell != centre:
                t = obs.time_ms / 1000.0
                if visits:
                    # reports missed (e.g. while the daemon was down): the cells in between
                    # come from the plan the vehicle flew
                    for cell in self.tracker.between(visits[-1].cell, centre):
                        self.add_visit(Visit(t, cell, ()))
                self.add_visit(Visit(t, centre, obs.cells))
                self.tracker.advance_to(centre)
        return new

    def add_visit(self, visit: Visit) -> None:
        self.flight.visits.append(visit)
        self.persist({"r": "visit", "t": visit.time_s, "c": list(visit.cell),
                      "s": [[x, y, int(o)] for (x, y), o in visit.sensed]})

    def retime_visit(self, cell: Cell, time_s: float) -> None:
        """The exact simulated time of the last visit, if it is at cell (lockstep steps
        carry it to the ms, reports only to their own clock)."""
        visits = self.flight.visits
        if visits and visits[-1].cell == cell:
            v = visits[-1]
            visits[-1] = Visit(time_s, v.cell, v.sensed)

    def fill_to(self, goal: Cell) -> int:
        """The vehicle arrived at goal without reporting every cell: what it flew is the
        rest of the plan. Returns how many visits were filled in."""
        visits = self.flight.visits
        filled = 0
        if visits:
            for cell in self.tracker.between(visits[-1].cell, goal) + [goal]:
                if cell != visits[-1].cell:
                    self.add_visit(Visit(visits[-1].time_s, cell, ()))
                    filled += 1
        return filled

    def belief_state(self) -> list[list[int]]:
        """The observed cells as [x, y, occupied] rows (the report's belief)."""
        return [[int(x), int(y), int(o)] for (x, y), o in self.belief.observed_cells()]

    def close(self) -> None:
        if self.statelog is not None:
            self.statelog.close()


__all__ = ["Knowledge"]
