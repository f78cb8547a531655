"""What a planner answers: a request, a path and what it measures, the choice and its bound."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mission_planner.habitat import FloatMap
from mission_planner.scenario import Cell
from mission_planner.search import node_costs, path_length

__all__ = ["BUDGET_EPS", "PathPlan", "PlanChoice", "PlanRequest", "make_plan"]

BUDGET_EPS = 1e-9


@dataclass(frozen=True)
class PathPlan:
    """One path and what it measures (docs/model.md, section 5). `risk` is the danger term of the
    cost mode summed over the cells entered: the danger sum (linear) or -ln(safety)
    (survival); the bound mode's LARAC and exact searches minimise it."""

    w: float
    path: list[Cell]
    length: float
    danger_sum: float
    cost: float
    safety: float
    risk: float = math.nan


@dataclass(frozen=True)
class PlanRequest:
    start: Cell
    goal: Cell
    budget: float | None = None  # max length in cell units (bound mode), None = fixed w


@dataclass(frozen=True)
class PlanChoice:
    """The chosen path; in bound mode also every path found that fit the budget, how it
    was searched, how many searches it took, and (LARAC, exact) a lower bound on the risk
    of any path that fits."""

    chosen: PathPlan
    budget: float | None
    candidates: list[PathPlan] = field(default_factory=list)
    search: str = "fixed"
    searches: int = 1
    lower_bound: float | None = None

    @property
    def gap(self) -> float | None:
        """Chosen risk minus the lower bound (0: provably optimal)."""
        if self.lower_bound is None:
            return None
        return max(0.0, self.chosen.risk - self.lower_bound)

    def summary(self) -> dict[str, Any]:
        """The search report of `plan --json` and the daemon's replan log."""
        return {"search": self.search, "searches": self.searches, "w": self.chosen.w,
                "length": self.chosen.length, "danger_sum": self.chosen.danger_sum,
                "risk": self.chosen.risk, "budget": self.budget,
                "lower_bound": self.lower_bound, "gap": self.gap}


def make_plan(danger: FloatMap, cost_mode: str, w: float, xy: npt.NDArray[np.int64],
              cost: float, length: float | None = None) -> PathPlan:
    """A PathPlan from an (n, 2) path array (start first); `length` as the search summed
    it (else counted from the path)."""
    entered = xy[1:]
    p = danger[entered[:, 1], entered[:, 0]]
    r = node_costs(p, 1.0, cost_mode)
    path: list[Cell] = list(map(tuple, xy.tolist()))
    return PathPlan(w, path, path_length(xy) if length is None else length, float(p.sum()),
                    float(cost),
                    float(np.prod(1.0 - p)), float(r.sum()))
