"""LARAC within a length budget: fits, never riskier than the sweep, a valid lower bound."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission_planner.exact import exact_path
from mission_planner.larac import larac
from mission_planner.plans import BUDGET_EPS, PlanRequest
from mission_planner.search import octile
from mission_planner.sweep import Planner

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
PSI = 0.1


@st.composite
def cases(draw: st.DrawFn) -> tuple[np.ndarray, PlanRequest]:
    n = draw(st.integers(5, 14))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    danger = np.where(rng.random((n, n)) < 0.35, rng.random((n, n)), 0.02)
    start = (0, int(rng.integers(0, n)))
    goal = (n - 1, int(rng.integers(0, n)))
    bound = draw(st.sampled_from([1.0, 1.05, 1.1, 1.25, 1.5, 2.0]))
    return danger, PlanRequest(start, goal, bound * octile(start, goal))


@FAST
@given(cases(), st.sampled_from(["linear", "survival"]))
def test_larac_fits_and_is_never_riskier_than_the_sweep(case, cost: str) -> None:
    danger, req = case
    assert req.budget is not None
    got = larac(danger, req, PSI, cost)
    (sweep,) = Planner(PSI, cost, workers=1).choose(danger, [req], search="sweep")
    assert got.chosen.length <= req.budget + BUDGET_EPS
    assert got.chosen.path[0] == req.start and got.chosen.path[-1] == req.goal
    assert got.chosen.risk <= sweep.chosen.risk + 1e-9
    assert got.searches >= 1


@FAST
@given(cases())
def test_larac_lower_bound_is_never_above_the_exact_optimum(case) -> None:
    danger, req = case
    got = larac(danger, req, PSI)
    best = exact_path(danger, req, PSI)
    assert best.chosen.risk <= got.chosen.risk + 1e-9
    assert got.lower_bound is not None and got.lower_bound <= best.chosen.risk + 1e-9
    assert got.gap is not None and got.gap >= 0.0


def test_distance_criterion_is_the_least_risky_shortest_path() -> None:
    danger = np.full((5, 7), 0.1)
    danger[2, 1:6] = 0.9          # the straight row is dangerous; equal-length detours are not
    req = PlanRequest((0, 2), (6, 2), 1.5 * 6)
    got = larac(danger, req, PSI, criterion="distance")
    assert got.chosen.length == 6.0 and got.searches == 1
    (sweep,) = Planner(PSI, workers=1).choose(danger, [req], criterion="distance")
    assert sweep.chosen.length == 6.0
    assert got.chosen.danger_sum <= sweep.chosen.danger_sum


def test_a_fitting_least_risk_path_is_optimal_with_zero_gap() -> None:
    danger = np.full((6, 6), 0.2)
    req = PlanRequest((0, 0), (5, 5), 2.0 * octile((0, 0), (5, 5)))
    got = larac(danger, req, PSI)
    assert got.gap == 0.0 and got.lower_bound == got.chosen.risk


@FAST
@given(st.integers(0, 2**32 - 1), st.sampled_from([1.0, 1.05, 1.2, 1.5, 3.0]),
       st.sampled_from(["linear", "survival"]), st.booleans())
def test_a_fleet_sharing_a_goal_gets_each_requests_own_larac_answer(
        seed: int, bound: float, cost: str, prune: bool) -> None:
    # the fleet's shared w = 1 goal tree stands in for each request's own w = 1 search
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 16))
    danger = np.where(rng.random((n, n)) < 0.35, rng.random((n, n)), 0.02)
    goal = (n - 1, int(rng.integers(0, n)))
    starts = sorted({(int(rng.integers(0, n // 2)), int(rng.integers(0, n))) for _ in range(4)})
    reqs = [PlanRequest(s, goal, bound * octile(s, goal)) for s in starts]
    fleet = Planner(PSI, cost, prune=prune, workers=1).choose(danger, reqs, search="larac")
    for r, got in zip(reqs, fleet, strict=True):
        alone = larac(danger, r, PSI, cost, prune=prune)
        assert got.chosen == alone.chosen
        assert got.searches == alone.searches
        assert got.lower_bound == alone.lower_bound
