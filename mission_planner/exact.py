"""The exact least-risk path within a length budget: a resource-constrained search with
labels (docs/model.md, "Exact search").

Each label is a path from the start to a cell, as (length, risk). A label is dropped when
its length plus the octile distance to the goal exceeds the budget, when its risk plus the
least risk from its cell to the goal exceeds the LARAC path's risk (an upper bound), or
when another label at the same cell is no longer and no riskier (dominance). Labels are
expanded in order of risk plus the least risk to go (exact, from a goal tree at w = 1), so
the first label to reach the goal is optimal. Exponential in the worst case: for small
grids, to measure the gap of LARAC's hull.
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np

from mission_planner.errors import InputError
from mission_planner.habitat import FloatMap
from mission_planner.larac import larac
from mission_planner.plans import BUDGET_EPS, PathPlan, PlanChoice, PlanRequest, make_plan
from mission_planner.scenario import Cell
from mission_planner.search import SQRT2, GoalTree, node_costs, octile

__all__ = ["MAX_EXACT_CELLS", "MAX_LABELS", "ExactSearchTooLarge", "exact_path"]

MAX_EXACT_CELLS = 128 * 128
MAX_LABELS = 2_000_000
_TOL = 1e-12

_STEPS = ((1, 0, 1.0), (0, 1, 1.0), (-1, 0, 1.0), (0, -1, 1.0),
          (1, 1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2), (1, -1, SQRT2))


class ExactSearchTooLarge(InputError):
    """The grid or the label count is beyond what the exact search is meant for."""


def exact_path(danger: FloatMap, request: PlanRequest, psi: float,
               cost_mode: str = "linear") -> PlanChoice:
    """The least-risk path within the request's budget (ties: the shortest).

    Parameters
    ----------
    danger : P_s, (ny, nx), at most MAX_EXACT_CELLS cells.
    request : start, goal and budget (not None).
    psi, cost_mode : the eq. 5 edge cost (LARAC gives the upper bound).

    Returns
    -------
    PlanChoice with search "exact"; lower_bound is the optimum's risk (gap 0). If the
    budget admits no path, the shortest path (as LARAC gives it) with no bound.

    Raises
    ------
    ExactSearchTooLarge : grid above MAX_EXACT_CELLS, or more than MAX_LABELS labels.
    """
    ny, nx = danger.shape
    if ny * nx > MAX_EXACT_CELLS:
        raise ExactSearchTooLarge(f"search exact: for grids of at most {MAX_EXACT_CELLS}"
                                  f" cells; this one has {ny * nx} (use larac)")
    if request.budget is None:
        raise ValueError("the exact search needs a length budget")
    upper = larac(danger, request, psi, cost_mode)
    if upper.lower_bound is None or upper.gap == 0.0 or request.start == request.goal:
        return PlanChoice(upper.chosen, upper.budget, upper.candidates, "exact",
                          upper.searches, upper.lower_bound)
    budget = request.budget + BUDGET_EPS
    risk = node_costs(danger, 1.0, cost_mode)
    togo = GoalTree(risk, 0.0, request.goal).dist   # least risk to the goal, every cell
    ub = upper.chosen.risk * (1.0 + 1e-9) + _TOL
    goal = request.goal
    gx, gy = goal
    # label arrays: cell, length, risk, parent label
    cells: list[Cell] = [request.start]
    lens = [0.0]
    risks = [0.0]
    parent = [-1]
    alive = [True]
    front: dict[Cell, list[int]] = {request.start: [0]}
    seq = itertools.count()
    heap: list[tuple[float, float, int, int, int]] = []
    sx, sy = request.start
    heapq.heappush(heap, (float(togo[sy, sx]), octile(request.start, goal), sy * nx + sx,
                          next(seq), 0))
    best = -1
    while heap:
        _, _, _, _, lab = heapq.heappop(heap)
        if not alive[lab]:
            continue
        cx, cy = cells[lab]
        if (cx, cy) == goal:
            best = lab
            break
        l0, r0 = lens[lab], risks[lab]
        for dx, dy, d in _STEPS:
            x, y = cx + dx, cy + dy
            if not (0 <= x < nx and 0 <= y < ny):
                continue
            ln = l0 + d
            left = octile((x, y), goal)
            if ln + left > budget:
                continue
            rk = r0 + float(risk[y, x])
            if rk + float(togo[y, x]) > ub:
                continue
            c = (x, y)
            labs = front.setdefault(c, [])
            if any(lens[o] <= ln + _TOL and risks[o] <= rk + _TOL for o in labs):
                continue
            for o in labs:
                if ln <= lens[o] + _TOL and rk <= risks[o] + _TOL:
                    alive[o] = False
            labs[:] = [o for o in labs if alive[o]]
            new = len(cells)
            if new >= MAX_LABELS:
                raise ExactSearchTooLarge(f"search exact: passed {MAX_LABELS} labels "
                                          "(use larac)")
            cells.append(c)
            lens.append(ln)
            risks.append(rk)
            parent.append(lab)
            alive.append(True)
            labs.append(new)
            heapq.heappush(heap, (rk + float(togo[y, x]), ln + left, y * nx + x, next(seq),
                                  new))
    if best < 0:  # rounding kept LARAC's own path out: it is then the optimum
        return PlanChoice(upper.chosen, upper.budget, upper.candidates, "exact",
                          upper.searches + 2, upper.chosen.risk)
    path: list[Cell] = []
    lab = best
    while lab >= 0:
        path.append(cells[lab])
        lab = parent[lab]
    path.reverse()
    xy = np.asarray(path, dtype=np.int64)
    ncost = risk  # w = 1 cost of the path, for the record
    cost = float(ncost[xy[1:, 1], xy[1:, 0]].sum())
    plan: PathPlan = make_plan(danger, cost_mode, 1.0, xy, cost)
    if plan.risk > upper.chosen.risk:  # equal up to rounding: keep LARAC's
        plan = upper.chosen
    return PlanChoice(plan, upper.budget, [plan], "exact", upper.searches + 2, plan.risk)
