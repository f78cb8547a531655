"""LARAC (Juttner et al. 2001): the least-risk path within a length budget by Lagrangian
relaxation over the eq. 5 edge cost (docs/model.md, "LARAC").

Minimising (1 - w) psi L + w R is minimising R + lambda L with lambda = (1 - w) psi / w,
so every search is a goal tree at some w. The two end points are w = 1 (least risk, ties
to the shortest) and w = 0 with ties to the least risk (the least risk among the shortest
paths). While the least-risk path is too long, the multiplier of the line through the
current too-long path pc and fitting path pd gives the next search; its path replaces pc
or pd, until a search finds nothing below that line. Then lambda is the maximiser of the
Lagrangian dual and R(pd) + lambda (L(pd) - B) is a lower bound on the risk of every path
that fits: the gap is known.

Searches run over the budget ellipse (`ellipse.budget_region`): it holds every path that
fits, so the constrained optimum is the same, and the relaxation over it is at least as
tight as over the whole grid.
"""

from __future__ import annotations

from dataclasses import dataclass

from mission_planner.ellipse import budget_region
from mission_planner.habitat import FloatMap
from mission_planner.plans import BUDGET_EPS, PathPlan, PlanChoice, PlanRequest, make_plan
from mission_planner.search import Region, octile, tree_walks

__all__ = ["MAX_SEARCHES", "larac"]

MAX_SEARCHES = 40  # a safety net: the iteration converges in a handful (docs/benchmarks.md)
_LINE_TOL = 1e-9


@dataclass
class _Searcher:
    """Goal-tree searches for one request over one danger map (and counts them)."""

    danger: FloatMap
    psi: float
    cost_mode: str
    request: PlanRequest
    region: Region | None
    count: int = 0

    def at(self, w: float, tie_to_risk: bool = False,
           region: Region | None = None) -> PathPlan:
        self.count += 1
        r = self.request
        region = region or self.region
        step = (1.0 - w) * self.psi
        ((xy, cost, length),) = tree_walks(self.danger, w, step, r.goal, [r.start], region,
                                           self.cost_mode, tie_to_risk)
        return make_plan(self.danger, self.cost_mode, w, xy, cost, length)


def _fits(p: PathPlan, budget: float) -> bool:
    return p.length <= budget + BUDGET_EPS


def larac(danger: FloatMap, request: PlanRequest, psi: float, cost_mode: str = "linear",
          criterion: str = "risk", prune: bool = True, *,
          least_risk: PathPlan | None = None) -> PlanChoice:
    """The LARAC path of one bounded request.

    Parameters
    ----------
    danger : P_s, (ny, nx).
    request : start, goal and budget (cell units; not None).
    psi, cost_mode : the eq. 5 edge cost.
    criterion : "risk" (least risk within the budget) or "distance" (the shortest path,
        ties to the least risk: one search).
    prune : search only the budget ellipse.
    least_risk : the w = 1 path from the start found by a search over a superset of this
        request's search region (a fleet's shared goal tree). Used in place of this
        request's own w = 1 search when it fits the budget: it then lies inside the
        ellipse and is the path that search would find (`Planner.choose`).

    Returns
    -------
    PlanChoice with search "larac", the searches made and the lower bound (risk).

    Raises
    ------
    ValueError : request without a budget, or an unknown criterion.
    """
    if request.budget is None:
        raise ValueError("LARAC needs a length budget")
    if criterion not in ("risk", "distance"):
        raise ValueError(f"unknown criterion {criterion!r}")
    budget = request.budget
    if request.start == request.goal:
        p = PathPlan(1.0, [request.goal], 0.0, 0.0, 0.0, 1.0, 0.0)
        return PlanChoice(p, budget, [p], "larac", 0, 0.0)
    region = (budget_region(danger.shape, request.goal, [(request.start, budget)])
              if prune else None)
    s = _Searcher(danger, psi, cost_mode, request, region)
    # every shortest path lies where octile(s, c) + octile(c, g) is the octile distance
    lane = (budget_region(danger.shape, request.goal,
                          [(request.start, octile(request.start, request.goal))])
            if prune else None)
    shortest = s.at(0.0, tie_to_risk=True, region=lane)
    if criterion == "distance" or not _fits(shortest, budget):
        # nothing shorter exists: the shortest path (least risk among them) is the answer
        lb = shortest.risk if _fits(shortest, budget) and criterion == "risk" else None
        return PlanChoice(shortest, budget, [shortest] if _fits(shortest, budget) else [],
                          "larac", s.count, lb)
    if least_risk is not None and _fits(least_risk, budget):
        s.count += 1   # the shared search, made (in part) for this request
        pc = least_risk
    else:
        pc = s.at(1.0)
    found = [shortest]
    if _fits(pc, budget):
        # least risk overall and it fits: optimal, the bound is its own risk
        return PlanChoice(pc, budget, [pc, shortest], "larac", s.count, pc.risk)
    pd = shortest
    lower = None
    while s.count < MAX_SEARCHES:
        if not pd.risk > pc.risk:
            lower = pd.risk
            break
        lam = (pd.risk - pc.risk) / (pc.length - pd.length)
        w = psi / (psi + lam)
        r = s.at(w)
        line = pc.risk + lam * pc.length
        below = r.risk + lam * r.length
        if below >= line - _LINE_TOL * max(1.0, abs(line)):
            # nothing below the line: lambda maximises the dual, whose value is the bound
            lower = min(below, pd.risk + lam * pd.length) - lam * budget
            break
        if _fits(r, budget):
            found.append(r)
            pd = r
        else:
            pc = r
    best = min(found, key=lambda p: (p.risk, p.length))
    if lower is not None:
        lower = min(lower, best.risk)
    return PlanChoice(best, budget, found, "larac", s.count, lower)
