"""The scenario's schedule of planner changes, followed by one agent
(docs/model.md#planner-changes).

The rule is `mavplan simulate`'s (mission_planner.schedule): a change reaches the UAV at its
first cell centre at or after `t_s`, timed by its own flight (flown length at its speed),
so that the daemon in lockstep adopts every change at the same cell as the simulation and
makes the same replans. The agent calls `at_take_off` before the first mission and
`at_centre` when its vehicle reaches a cell centre; the settings in force are the
replanner's, so a change made meanwhile by a ground station is kept under the schedule's.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Protocol

from mission_planner.errors import InputError
from mission_planner.scenario import Cell, Scenario, UavSpec
from mission_planner.schedule import ChangeRecord, UavSchedule, model_time_s, planner_of, run_with
from mission_planner.simulate import RunConfig

log = logging.getLogger(__name__)

__all__ = ["Reconfigurable", "ScheduleFollower"]


class Reconfigurable(Protocol):
    """What the follower needs of the replanner: the settings in force, and a way to
    replace them (the replan is the agent's)."""

    @property
    def config(self) -> RunConfig: ...

    def reconfigure(self, config: RunConfig) -> None: ...


class ScheduleFollower:
    """One UAV's `[[planner.change]]` schedule, applied to its replanner."""

    def __init__(self, scenario: Scenario, spec: UavSpec) -> None:
        self.spec = spec
        self.cell_m = scenario.grid.cell_size_m
        self._schedule = UavSchedule(spec.id, planner_of(RunConfig()), scenario.schedule)
        self._centres = 1   # cells flown so far that were looked at (the start: take-off)

    @property
    def records(self) -> list[ChangeRecord]:
        """The changes adopted so far, in order."""
        return self._schedule.records

    def _reach(self, replanner: Reconfigurable, now_s: float, cell: Cell,
               take_off: bool) -> str | None:
        sch = self._schedule
        if not sch.pending:
            return None
        sch.config = planner_of(replanner.config)   # the settings in force, wherever from
        n = len(sch.records)
        try:
            if not sch.reach(now_s, cell, take_off):
                return None
        except InputError as exc:   # e.g. "use the bound" after a ground station dropped it
            log.error("uav %d: scheduled change not applied: %s", self.spec.id, exc)
            return None
        replanner.reconfigure(run_with(replanner.config, sch.config))
        effect = "; ".join(r.effect for r in sch.records[n:])
        log.info("uav %d: scheduled planner change at %.2f s (%s): %s", self.spec.id, now_s,
                 cell, effect)
        return f"change: {effect}"

    def at_take_off(self, replanner: Reconfigurable) -> bool:
        """The changes at t_s = 0, before the first mission; True if the settings changed."""
        return self._reach(replanner, 0.0, self.spec.start, True) is not None

    def at_centre(self, replanner: Reconfigurable, cells: Sequence[Cell]) -> str | None:
        """The vehicle has flown `cells` (from its start) and reached the last one's centre:
        the changes due there (once per centre). Returns the replan trigger
        ("change: w 1 -> 0") if the settings changed (the caller replans), None otherwise,
        also at the goal."""
        if len(cells) <= self._centres:
            return None     # no new centre (the start is take-off's)
        self._centres = len(cells)
        if cells[-1] == self.spec.goal:
            return None
        now_s = model_time_s(cells, self.cell_m, self.spec.speed_mps)
        return self._reach(replanner, now_s, cells[-1], False)
