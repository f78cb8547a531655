"""Choosing a path: fixed w, or a search within a time bound (docs/model.md#time-bound).

A `PlanRequest` asks for a path from a cell to a goal, optionally within a length
budget (cell units). Fixed-w requests heading to the same goal share one goal-rooted
search. Bound mode has three searches (docs/model.md):
- `sweep`: the paper's method and the baseline: w = 1, 1 - dw, ..., 0, one goal tree per
  (goal, w) for the whole fleet, the least-danger (or shortest) path that fits;
- `larac`: the Lagrangian search of `mission_planner.larac`, per request;
- `exact`: the label search of `mission_planner.exact` (small grids).
In bound mode the searches run over the budget ellipse (`ellipse.budget_region`), and the
weights (sweep) or requests (larac, exact) in parallel threads: the kernels release the
GIL, and each search is independent, so threads change no result.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from mission_planner.ellipse import budget_region
from mission_planner.exact import exact_path
from mission_planner.habitat import FloatMap
from mission_planner.larac import larac
from mission_planner.plans import BUDGET_EPS, PathPlan, PlanChoice, PlanRequest, make_plan
from mission_planner.scenario import Cell
from mission_planner.search import Region, octile, tree_walks

__all__ = ["BUDGET_EPS", "SEARCHES", "PathPlan", "PlanChoice", "PlanRequest", "Planner",
           "budget_for", "l_min", "select", "sweep_weights"]

SEARCHES = ("sweep", "larac", "exact")

T = TypeVar("T")
R = TypeVar("R")


def sweep_weights(w_step: float) -> list[float]:
    """w = 1, 1 - dw, ..., down to 0 inclusive (docs/model.md#time-bound)."""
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


THREADS_ENV = "MAVPLAN_PLANNER_THREADS"


def default_workers() -> int:
    """Threads for independent searches: `MAVPLAN_PLANNER_THREADS` if set (a campaign's
    worker processes set 1: their parallelism is the processes), else the cores, at most 4."""
    raw = os.environ.get(THREADS_ENV, "").strip()
    if raw.isdigit() and int(raw) > 0:
        return int(raw)
    return max(1, min(4, os.cpu_count() or 1))


def _pmap(fn: Callable[[T], R], items: Sequence[T], workers: int) -> list[R]:
    """fn over items, in threads when there are several (results in input order)."""
    if workers <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(max_workers=min(workers, len(items))) as ex:
        return list(ex.map(fn, items))


class Planner:
    """Paths for many requests over one danger map.

    `prune` restricts bound-mode searches to the budget ellipse; `workers` is the number
    of threads for independent searches (1: serial). Neither changes a result.
    """

    def __init__(self, psi: float, cost_mode: str = "linear", prune: bool = True,
                 workers: int | None = None) -> None:
        if not psi > 0.0:
            raise ValueError("psi must be positive")
        self.psi = psi
        self.cost_mode = cost_mode
        self.prune = prune
        self.workers = default_workers() if workers is None else max(1, workers)

    def _plans(self, danger: FloatMap, w: float, goal: Cell, starts: list[Cell],
               region: Region | None = None) -> dict[Cell, PathPlan]:
        step = (1.0 - w) * self.psi
        todo = sorted({s for s in starts if s != goal})
        out = {goal: PathPlan(w, [goal], 0.0, 0.0, 0.0, 1.0, 0.0)}
        if todo:
            walks = tree_walks(danger, w, step, goal, todo, region, self.cost_mode)
            for s, (xy, cost, length) in zip(todo, walks, strict=True):
                out[s] = make_plan(danger, self.cost_mode, w, xy, cost, length)
        return out

    def paths_at(self, danger: FloatMap, w: float,
                 requests: Sequence[PlanRequest]) -> list[PathPlan]:
        """The least-cost path of each request at one weight (whole grid)."""
        by_goal: dict[Cell, list[Cell]] = {}
        for r in requests:
            by_goal.setdefault(r.goal, []).append(r.start)
        plans = {g: self._plans(danger, w, g, starts) for g, starts in by_goal.items()}
        return [plans[r.goal][r.start] for r in requests]

    def choose(self, danger: FloatMap, requests: Sequence[PlanRequest], *, w: float | None = None,
               w_step: float = 0.1, criterion: str = "risk",
               search: str = "sweep") -> list[PlanChoice]:
        """Fixed w for requests without a budget; `search` for those with one."""
        if search not in SEARCHES:
            raise ValueError(f"unknown search {search!r}")
        if criterion not in ("risk", "distance"):
            raise ValueError(f"unknown criterion {criterion!r}")
        fixed = [i for i, r in enumerate(requests) if r.budget is None]
        bounded = [i for i, r in enumerate(requests) if r.budget is not None]
        result: list[PlanChoice | None] = [None] * len(requests)
        if fixed:
            plans = self.paths_at(danger, 1.0 if w is None else w, [requests[i] for i in fixed])
            for i, p in zip(fixed, plans, strict=True):
                result[i] = PlanChoice(chosen=p, budget=None)
        if bounded:
            sub = [requests[i] for i in bounded]
            if search == "sweep":
                chosen = self._sweep(danger, sub, sweep_weights(w_step), criterion)
            elif search == "larac":
                shared = self._least_risk(danger, sub) if criterion == "risk" else {}
                chosen = _pmap(lambda ir: larac(danger, ir[1], self.psi, self.cost_mode,
                                                criterion, self.prune,
                                                least_risk=shared.get(ir[0])),
                               list(enumerate(sub)), self.workers)
            else:
                chosen = _pmap(lambda r: exact_path(danger, r, self.psi, self.cost_mode)
                               if criterion == "risk" else
                               larac(danger, r, self.psi, self.cost_mode, criterion),
                               sub, self.workers)
            for i, c in zip(bounded, chosen, strict=True):
                result[i] = c
        return [r for r in result if r is not None]

    def _least_risk(self, danger: FloatMap,
                    requests: Sequence[PlanRequest]) -> dict[int, PathPlan]:
        """The w = 1 path of every request whose goal two or more requests share: one goal
        tree per goal, over the union of their ellipses, for LARAC.

        A path of it that fits a request's budget lies inside that request's ellipse, and
        it is then exactly the path of LARAC's own w = 1 search over the ellipse: along it
        the labels of the larger region and of the ellipse agree, and the tie rule (the
        lowest-index successor among those offering the least label) picks among fewer
        candidates that include the larger region's choice. A path that does not fit is
        not used (LARAC searches its ellipse itself).
        """
        by_goal: dict[Cell, list[int]] = {}
        for i, r in enumerate(requests):
            if r.start != r.goal and r.budget is not None:
                by_goal.setdefault(r.goal, []).append(i)
        tasks = [(g, idx) for g, idx in by_goal.items() if len(idx) > 1]

        def one(task: tuple[Cell, list[int]]) -> dict[int, PathPlan]:
            goal, idx = task
            trips = [(requests[i].start, float(requests[i].budget or 0.0)) for i in idx]
            region = budget_region(danger.shape, goal, trips) if self.prune else None
            starts = sorted({requests[i].start for i in idx})
            walks = tree_walks(danger, 1.0, 0.0, goal, starts, region, self.cost_mode)
            plans = {s: make_plan(danger, self.cost_mode, 1.0, xy, cost, length)
                     for s, (xy, cost, length) in zip(starts, walks, strict=True)}
            return {i: plans[requests[i].start] for i in idx}

        out: dict[int, PathPlan] = {}
        for res in _pmap(one, tasks, self.workers):
            out.update(res)
        return out

    def _sweep(self, danger: FloatMap, requests: Sequence[PlanRequest], ws: list[float],
               criterion: str) -> list[PlanChoice]:
        """The w sweep; one goal tree per (goal, w), over the union of the ellipses.

        w = 1 is searched over the whole grid: its cost at a start is the least risk R1 of
        any path from there. A path found inside the region at w < 1 is then the whole
        grid's least-cost path when it does not fit (the whole grid's path, if it fitted,
        would lie inside and be found), or when its cost is at most
        step * budget + w * R1 (a path leaving the region is longer than the budget and
        no less risky than R1, so it costs more). A fitting path without that proof is
        searched again over the whole grid.
        """
        by_goal: dict[Cell, list[int]] = {}
        for i, r in enumerate(requests):
            by_goal.setdefault(r.goal, []).append(i)
        regions: dict[Cell, Region | None] = {}
        for goal, idx in by_goal.items():
            trips = [(requests[i].start, float(requests[i].budget or 0.0)) for i in idx
                     if requests[i].start != goal]
            regions[goal] = budget_region(danger.shape, goal, trips) if self.prune else None
        extra: list[int] = [0] * len(requests)
        least_risk: dict[int, float] = {}

        def one(task: tuple[Cell, float]) -> dict[int, PathPlan]:
            goal, w = task
            idx = by_goal[goal]
            region = regions[goal] if w != 1.0 else None
            got = self._plans(danger, w, goal, [requests[i].start for i in idx], region)
            step = (1.0 - w) * self.psi
            out: dict[int, PathPlan] = {}
            redo: list[int] = []
            for i in idx:
                r = requests[i]
                p = got[r.start]
                out[i] = p
                budget = float(r.budget or 0.0)
                if (region is not None and r.start != goal and p.length <= budget + BUDGET_EPS
                        and not p.cost <= step * budget + w * least_risk[i]):
                    redo.append(i)
            if redo:
                full = self._plans(danger, w, goal, [requests[i].start for i in redo])
                for i in redo:
                    out[i] = full[requests[i].start]
                    extra[i] += 1
            return out

        firsts = [(g, ws[0]) for g in by_goal]
        rest = [(g, wv) for g in by_goal for wv in ws[1:]]
        head = _pmap(one, firsts, self.workers)
        for res in head:
            for i, p in res.items():
                least_risk[i] = p.cost if p.w == 1.0 else 0.0
        tail = _pmap(one, rest, self.workers)
        per_task = []
        for k in range(len(by_goal)):
            per_task.append(head[k])
            per_task.extend(tail[k * (len(ws) - 1):(k + 1) * (len(ws) - 1)])
        per_w: dict[int, list[PathPlan]] = {i: [] for i in range(len(requests))}
        for res in per_task:   # tasks are in w order within each goal
            for i, p in res.items():
                per_w[i].append(p)
        out = []
        for i, r in enumerate(requests):
            c = select(per_w[i], r.budget, criterion)
            out.append(PlanChoice(c.chosen, c.budget, c.candidates, "sweep",
                                  len(ws) + extra[i], None))
        return out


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
