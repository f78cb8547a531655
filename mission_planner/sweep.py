"""Choosing a path: fixed w, or the sweep over w within a time bound (MODEL.md section 6).

A `PlanRequest` asks for a path from a cell to a goal, optionally within a length
budget (cell units). Requests heading to the same goal share one goal-rooted search per
weight, so a fleet replan costs one search per (goal, w), not per UAV.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mission_planner.habitat import FloatMap
from mission_planner.scenario import Cell
from mission_planner.search import GoalTree, node_costs, octile

BUDGET_EPS = 1e-9


@dataclass(frozen=True)
class PathPlan:
    """One least-cost path and what it measures (MODEL.md section 5)."""

    w: float
    path: list[Cell]
    length: float
    danger_sum: float
    cost: float
    safety: float


@dataclass(frozen=True)
class PlanRequest:
    start: Cell
    goal: Cell
    budget: float | None = None  # max length in cell units (bound mode), None = fixed w


@dataclass(frozen=True)
class PlanChoice:
    """The chosen path; in bound mode also every path that fit the budget."""

    chosen: PathPlan
    budget: float | None
    candidates: list[PathPlan] = field(default_factory=list)


def sweep_weights(w_step: float) -> list[float]:
    """w = 1, 1 - dw, ..., down to 0 inclusive (MODEL.md section 6)."""
    ws: list[float] = []
    k = 0
    while True:
        w = round(1.0 - k * w_step, 12)
        if w <= 1e-12:
            break
        ws.append(w)
        k += 1
    ws.append(0.0)
    return ws


def budget_for(bound: float, l_min: float, flown: float) -> float:
    """The whole trip fits bound * L_min: after flying f, a replan must fit the rest."""
    return bound * l_min - flown


class Planner:
    """Least-cost paths for many requests over one danger map."""

    def __init__(self, psi: float, cost_mode: str = "linear") -> None:
        if not psi > 0.0:
            raise ValueError("psi must be positive")
        self.psi = psi
        self.cost_mode = cost_mode

    def paths_at(self, danger: FloatMap, w: float,
                 requests: Sequence[PlanRequest]) -> list[PathPlan]:
        """The least-cost path of each request at one weight."""
        ncost = node_costs(danger, w, self.cost_mode)
        step = (1.0 - w) * self.psi
        out: list[PathPlan | None] = [None] * len(requests)
        by_goal: dict[Cell, list[int]] = {}
        for i, r in enumerate(requests):
            by_goal.setdefault(r.goal, []).append(i)
        for goal, idx in by_goal.items():
            starts = [requests[i].start for i in idx if requests[i].start != goal]
            tree = GoalTree(ncost, step, goal, starts) if starts else None
            for i in idx:
                r = requests[i]
                if r.start == goal or tree is None:
                    out[i] = PathPlan(w, [goal], 0.0, 0.0, 0.0, 1.0)
                    continue
                res = tree.path_from(r.start)
                xy = tree.path_array(r.start)[1:]   # the cells entered (start excluded)
                p = danger[xy[:, 1], xy[:, 0]]
                dsum, safety = float(p.sum()), float(np.prod(1.0 - p))
                out[i] = PathPlan(w, res.path, res.length, dsum, res.cost, safety)
        return [p for p in out if p is not None]

    def choose(self, danger: FloatMap, requests: Sequence[PlanRequest], *, w: float | None = None,
               w_step: float = 0.1, criterion: str = "risk") -> list[PlanChoice]:
        """Fixed w for requests without a budget; the sweep for those with one."""
        fixed = [i for i, r in enumerate(requests) if r.budget is None]
        swept = [i for i, r in enumerate(requests) if r.budget is not None]
        result: list[PlanChoice | None] = [None] * len(requests)
        if fixed:
            plans = self.paths_at(danger, 1.0 if w is None else w, [requests[i] for i in fixed])
            for i, p in zip(fixed, plans, strict=True):
                result[i] = PlanChoice(chosen=p, budget=None)
        if swept:
            sub = [requests[i] for i in swept]
            per_w = [self.paths_at(danger, wv, sub) for wv in sweep_weights(w_step)]
            for j, i in enumerate(swept):
                options = [plans[j] for plans in per_w]
                result[i] = select(options, requests[i].budget, criterion)
        return [r for r in result if r is not None]


def select(options: Sequence[PathPlan], budget: float | None, criterion: str) -> PlanChoice:
    """Among paths that fit the budget, the least danger (risk) or least length (distance).

    Ties keep the earlier option (the larger w). The w = 0 path is the shortest, so a
    candidate exists whenever the budget admits the octile distance; if rounding or a
    budget already exhausted admits none, the shortest path is taken.
    """
    fits = [p for p in options if budget is None or p.length <= budget + BUDGET_EPS]
    pool = fits or [min(options, key=lambda p: (p.length, -p.w))]
    if criterion == "risk":
        best = min(pool, key=lambda p: (p.danger_sum, p.length))
    elif criterion == "distance":
        best = min(pool, key=lambda p: (p.length, p.danger_sum))
    else:
        raise ValueError(f"unknown criterion {criterion!r}")
    return PlanChoice(chosen=best, budget=budget, candidates=list(fits))


def l_min(start: Cell, goal: Cell) -> float:
    """Base trip length: the octile distance (no cell is forbidden)."""
    return octile(start, goal)
