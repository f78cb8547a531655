"""Following a scenario's schedule of planner changes, one UAV at a time
(docs/model.md#planner-changes).

`mavplan simulate` and the replan daemon in lockstep both follow a schedule through a
`UavSchedule` per UAV, at the same moments (the UAV's cell centres, timed by its own flown
length at its speed), so that the two fly the same paths and make the same replans.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from mission_planner.errors import InputError, ScenarioError
from mission_planner.planner_change import (
    PlannerChange,
    PlannerChangeError,
    apply_change,
    describe_change,
)
from mission_planner.scenario import Cell, PlannerConfig

if TYPE_CHECKING:
    from mission_planner.simulate import RunConfig

__all__ = ["ChangeRecord", "UavSchedule", "check_schedule", "model_time_s", "planner_of",
           "run_with"]

# the simulation's SAME_INSTANT_S: times this close are one instant
SAME_INSTANT_S = 1e-9

_SQRT2 = math.sqrt(2.0)   # a diagonal step (as search.SQRT2; search pulls in numba)


@dataclass(frozen=True)
class ChangeRecord:
    """A change one UAV adopted: when it was scheduled, when and where it took effect."""

    uav: int
    t_s: float
    applied_s: float
    cell: Cell
    effect: str

    def to_json(self) -> dict[str, object]:
        return {"uav": self.uav, "t_s": self.t_s, "applied_s": self.applied_s,
                "cell": list(self.cell), "effect": self.effect}


def planner_of(run: RunConfig) -> PlannerConfig:
    """The planner settings of a run."""
    return run.planner


def run_with(run: RunConfig, planner: PlannerConfig) -> RunConfig:
    """`run` flying `planner`'s settings, w written as `RunConfig.from_scenario` writes it
    (None in bound mode, the number in fixed mode), so that equal settings compare equal."""
    w = None if planner.bound is not None else planner.fixed_w
    return replace(run, planner=replace(planner, w=w))


def check_schedule(changes: Sequence[PlannerChange], uav_ids: Iterable[int],
                   config: PlannerConfig, source: str) -> None:
    """Every change applies, in time order, at every UAV it reaches, starting from `config`.

    Parameters
    ----------
    changes : the schedule, in file order.
    uav_ids : the fleet.
    config : the settings at take-off (the scenario's, or those of command-line flags).
    source : the file, named in errors.

    Raises
    ------
    ScenarioError : `source: planner.change[i].field: reason`, e.g. w = -1 with no bound.
    """
    order = sorted(enumerate(changes), key=lambda ic: ic[1].t_s or 0.0)
    for uid in uav_ids:
        cfg = config
        for i, ch in order:
            if not ch.applies_to(uid):
                continue
            try:
                cfg = apply_change(cfg, ch)
            except PlannerChangeError as exc:
                raise ScenarioError(f"{source}: planner.change[{i}].{exc.field}: "
                                    f"{exc.reason}") from None


def model_time_s(cells: Sequence[Cell], cell_size_m: float, speed_mps: float) -> float:
    """The time a UAV reaches the last of `cells` (flown from the first at constant speed),
    summed edge by edge in the simulation's order of operations, so equal to the bit."""
    t = 0.0
    for a, b in zip(cells, cells[1:], strict=False):
        t = t + (_SQRT2 if (a[0] != b[0] and a[1] != b[1]) else 1.0) * cell_size_m / speed_mps
    return t


class UavSchedule:
    """The changes that reach one UAV, and its planner settings in force.

    A change at `t_s` takes effect for the UAV at its first cell centre at or after `t_s`
    (where a plan made at `t_s` would first be acted on), a change at `t_s = 0` before the
    plan made at take-off. Changes reached at one centre apply in schedule order.
    """

    def __init__(self, uav_id: int, config: PlannerConfig,
                 changes: Sequence[PlannerChange]) -> None:
        self.uav_id = uav_id
        self.config = config
        todo = [c for c in changes if c.applies_to(uav_id)]
        self._todo = sorted(todo, key=lambda c: c.t_s or 0.0)  # stable: file order at ties
        self.records: list[ChangeRecord] = []

    @property
    def pending(self) -> int:
        return len(self._todo)

    def reach(self, now_s: float, cell: Cell, take_off: bool = False) -> bool:
        """Adopt the changes due at `now_s` (at take-off: those at t_s = 0); True if the
        settings in force changed (then the UAV replans)."""
        before = self.config
        while self._todo:
            c = self._todo[0]
            t_s = c.t_s or 0.0
            if (t_s > 0.0) if take_off else (t_s > now_s + SAME_INSTANT_S):
                break
            self._todo.pop(0)
            try:
                after = apply_change(self.config, c)
            except PlannerChangeError as exc:
                raise InputError(f"planner.change at t_s = {t_s:g} for UAV {self.uav_id}: "
                                 f"{exc}") from None
            self.records.append(ChangeRecord(self.uav_id, t_s, now_s, cell,
                                             describe_change(self.config, after)))
            self.config = after
        return self.config != before
