"""The w sweep within a time bound, and fixed-w mode (MODEL.md section 6)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission_planner.habitat import path_danger
from mission_planner.search import GoalTree, astar, node_costs, octile
from mission_planner.sweep import (
    BUDGET_EPS,
    PathPlan,
    Planner,
    PlanRequest,
    budget_for,
    l_min,
    select,
    sweep_weights,
)

FAST = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_sweep_weights_run_from_one_down_to_zero() -> None:
    assert sweep_weights(0.1) == [1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.0]
    assert sweep_weights(0.25) == [1.0, 0.75, 0.5, 0.25, 0.0]
    assert sweep_weights(0.3) == [1.0, 0.7, 0.4, 0.1, 0.0]  # 0 always included
    assert sweep_weights(1.0) == [1.0, 0.0]


def test_budget_and_base_length() -> None:
    assert l_min((0, 0), (3, 4)) == pytest.approx(4 + 3 * (math.sqrt(2) - 1))  # octile
    assert budget_for(1.2, 10.0, 3.5) == pytest.approx(8.5)


@st.composite
def worlds(draw: st.DrawFn):
    n = draw(st.integers(6, 14))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    danger = np.where(rng.random((n, n)) < 0.3, rng.random((n, n)), 0.02)
    goal = (n - 1, int(rng.integers(0, n)))
    starts = [(0, int(y)) for y in rng.choice(n, size=int(rng.integers(1, 4)), replace=False)]
    bound = draw(st.sampled_from([1.0, 1.1, 1.5, 3.0]))
    return danger, goal, starts, bound


def requests_for(goal, starts, bound):
    return [PlanRequest(s, goal, bound * l_min(s, goal)) for s in starts]


@FAST
@given(worlds(), st.sampled_from(["risk", "distance"]), st.sampled_from(["linear", "survival"]))
def test_bound_mode_paths_fit_their_budget_and_follow_the_criterion(world, criterion,
                                                                   cost) -> None:
    danger, goal, starts, bound = world
    planner = Planner(0.05, cost)
    reqs = requests_for(goal, starts, bound)
    choices = planner.choose(danger, reqs, criterion=criterion)
    per_w = [planner.paths_at(danger, w, reqs) for w in sweep_weights(0.1)]
    for j, (req, ch) in enumerate(zip(reqs, choices, strict=True)):
        assert req.budget is not None
        assert ch.budget == req.budget
        assert ch.chosen.length <= req.budget + BUDGET_EPS
        assert ch.candidates and all(p.length <= req.budget + BUDGET_EPS for p in ch.candidates)
        fitting = [p[j] for p in per_w if p[j].length <= req.budget + BUDGET_EPS]
        assert [p.w for p in ch.candidates] == [p.w for p in fitting]
        if criterion == "risk":
            assert ch.chosen.danger_sum == min(p.danger_sum for p in fitting)
        else:
            assert ch.chosen.length == min(p.length for p in fitting)
        assert ch.chosen.path[0] == req.start and ch.chosen.path[-1] == goal


@FAST
@given(worlds())
def test_each_swept_path_is_the_least_cost_path_at_its_w(world) -> None:
    danger, goal, starts, _ = world
    planner = Planner(0.05)
    reqs = [PlanRequest(s, goal) for s in starts]
    for w in (1.0, 0.5, 0.0):
        ncost, step = node_costs(danger, w), (1.0 - w) * 0.05
        for req, plan in zip(reqs, planner.paths_at(danger, w, reqs), strict=True):
            assert plan.w == w
            assert math.isclose(plan.cost, astar(ncost, step, req.start, goal).cost,
                                rel_tol=1e-9, abs_tol=1e-12)
            dsum, safety = path_danger(danger, plan.path)
            assert plan.danger_sum == dsum and plan.safety == safety
            if w == 0.0:
                assert math.isclose(plan.length, octile(req.start, goal), rel_tol=1e-12)


def test_fixed_w_mode_takes_the_path_at_that_w() -> None:
    rng = np.random.default_rng(4)
    danger = rng.random((10, 10)) * 0.5
    planner = Planner(0.1)
    reqs = [PlanRequest((0, 0), (9, 9)), PlanRequest((0, 9), (9, 9))]
    for w in (0.0, 0.5, 1.0):
        choices = planner.choose(danger, reqs, w=w)
        ncost, step = node_costs(danger, w), (1.0 - w) * 0.1
        for req, ch in zip(reqs, choices, strict=True):
            assert ch.budget is None and ch.candidates == []
            assert ch.chosen.w == w
            tree = GoalTree(ncost, step, req.goal, [req.start])
            assert ch.chosen.path == tree.path_from(req.start).path


def test_fixed_and_bound_requests_mix() -> None:
    danger = np.full((6, 6), 0.1)
    danger[2:4, 1:5] = 0.9
    planner = Planner(0.1)
    reqs = [PlanRequest((0, 3), (5, 3)), PlanRequest((0, 3), (5, 3), budget=5.0)]
    fixed, bounded = planner.choose(danger, reqs, w=1.0)
    assert fixed.budget is None and fixed.chosen.length > 5.0  # w = 1 goes around
    assert bounded.chosen.length <= 5.0 + BUDGET_EPS  # the bound forces the straight line


def test_grouped_requests_get_the_same_paths_as_single_ones() -> None:
    rng = np.random.default_rng(8)
    danger = rng.random((16, 16)) ** 3
    planner = Planner(0.05)
    reqs = [PlanRequest((0, y), (15, 8), 1.3 * l_min((0, y), (15, 8))) for y in (0, 5, 11, 15)]
    together = planner.choose(danger, reqs)
    for req, ch in zip(reqs, together, strict=True):
        (alone,) = planner.choose(danger, [req])
        assert alone.chosen == ch.chosen


def test_start_at_goal_is_a_one_cell_plan() -> None:
    planner = Planner(0.1)
    (plan,) = planner.paths_at(np.zeros((4, 4)), 0.5, [PlanRequest((2, 2), (2, 2))])
    assert plan.path == [(2, 2)] and plan.length == 0.0 and plan.safety == 1.0
    assert [plan.w, plan.length, plan.danger_sum, plan.cost, plan.safety, plan.risk] == [
        0.5, 0.0, 0.0, 0.0, 1.0, 0.0]


def _plan(w: float, length: float, dsum: float) -> PathPlan:
    return PathPlan(w, [(0, 0)], length, dsum, 0.0, 1.0 - dsum)


def test_select_criteria_and_fallback() -> None:
    opts = [_plan(1.0, 9.0, 0.1), _plan(0.5, 7.0, 0.3), _plan(0.0, 5.0, 0.9)]
    assert select(opts, 8.0, "risk").chosen.w == 0.5
    assert select(opts, 8.0, "distance").chosen.w == 0.0
    assert select(opts, None, "risk").chosen.w == 1.0
    fb = select(opts, 1.0, "risk")  # nothing fits: the shortest path
    assert fb.chosen.w == 0.0 and fb.candidates == []
    with pytest.raises(ValueError):
        select(opts, 8.0, "fastest")


def test_planner_rejects_bad_psi() -> None:
    with pytest.raises(ValueError, match="^psi must be positive$"):
        Planner(0.0)
    with pytest.raises(ValueError, match="^unknown criterion 'fastest'$"):
        select([_plan(1.0, 9.0, 0.1)], 8.0, "fastest")


def test_survival_cost_paths_are_the_least_cost_paths_of_that_mode() -> None:
    danger, goal, starts = ODD_DANGER, (9, 5), [(0, 4), (0, 0), (3, 9)]
    reqs = [PlanRequest(s, goal) for s in starts]
    planner = Planner(0.05, cost_mode="survival")
    for w in (1.0, 0.5):
        ncost, step = node_costs(danger, w, "survival"), (1.0 - w) * 0.05
        for req, plan in zip(reqs, planner.paths_at(danger, w, reqs), strict=True):
            assert math.isclose(plan.cost, astar(ncost, step, req.start, goal).cost,
                                rel_tol=1e-9, abs_tol=1e-12)


# a 10 x 10 map on which the budget ellipse alone does not prove most swept paths
# optimal: the pruned sweep searches the whole grid again at several w
ODD_DANGER = np.random.default_rng(21).random((10, 10)) ** 2
ODD_REQUEST = PlanRequest((0, 4), (9, 5), 1.1 * l_min((0, 4), (9, 5)))


@pytest.mark.parametrize(("w_step", "n_w"), [(0.1, 11), (0.25, 5)])
def test_unpruned_sweep_makes_one_search_per_weight(w_step: float, n_w: int) -> None:
    (ch,) = Planner(0.05, prune=False, workers=1).choose(ODD_DANGER, [ODD_REQUEST],
                                                         w_step=w_step)
    assert (ch.search, ch.searches) == ("sweep", n_w)


def test_pruned_sweep_counts_its_searches_of_the_whole_grid() -> None:
    """Each w is searched once in the ellipse, and at most once more over the whole grid
    (never w = 1, which is searched whole): between n_w and 2 n_w - 1 searches."""
    (pruned,) = Planner(0.05, prune=True, workers=1).choose(ODD_DANGER, [ODD_REQUEST])
    (whole,) = Planner(0.05, prune=False, workers=1).choose(ODD_DANGER, [ODD_REQUEST])
    assert pruned.chosen == whole.chosen
    assert 11 <= pruned.searches <= 21


def test_select_takes_a_path_at_the_budget_plus_tolerance() -> None:
    at = _plan(0.5, 8.0 + BUDGET_EPS, 0.2)
    over = _plan(0.4, 8.0 + 2.5 * BUDGET_EPS, 0.1)
    ch = select([_plan(1.0, 9.0, 0.05), over, at, _plan(0.0, 6.0, 0.9)], 8.0, "risk")
    assert ch.chosen is at and [p.w for p in ch.candidates] == [0.5, 0.0]


def test_select_fallback_tie_keeps_the_larger_w() -> None:
    a, b = _plan(0.2, 5.0, 0.4), _plan(0.1, 5.0, 0.3)
    assert select([_plan(1.0, 7.0, 0.1), b, a], 1.0, "risk").chosen is a
    assert select([a, b], 1.0, "distance").chosen is a


def test_requests_to_several_goals_get_the_paths_they_get_alone() -> None:
    """One sweep over requests heading to three goals: each gets its own goal's paths."""
    rng = np.random.default_rng(3)
    danger = rng.random((12, 12)) ** 2
    trips = [((0, 1), (11, 10)), ((0, 9), (11, 2)), ((2, 0), (11, 10)), ((1, 11), (10, 0))]
    reqs = [PlanRequest(s, g, 1.25 * l_min(s, g)) for s, g in trips]
    planner = Planner(0.05, workers=1)
    together = planner.choose(danger, reqs, search="sweep")
    for req, ch in zip(reqs, together, strict=True):
        (alone,) = planner.choose(danger, [req], search="sweep")
        assert ch.chosen == alone.chosen
        assert [p.path for p in ch.candidates] == [p.path for p in alone.candidates]
        assert ch.chosen.path[0] == req.start and ch.chosen.path[-1] == req.goal


# a map of low, even danger: there the proof holds at most w thanks to w * R1 alone
EVEN_DANGER = 0.05 + 0.1 * np.random.default_rng(3).random((10, 10)) ** 3


@pytest.mark.parametrize("danger", [ODD_DANGER, EVEN_DANGER], ids=["odd", "even"])
def test_pruned_sweep_searches_again_exactly_the_weights_it_cannot_prove(danger) -> None:
    """The count of whole-grid re-searches, derived from the rule (docs/model.md): at each
    w < 1 the path found in the budget ellipse is searched again over the whole grid when
    it fits and its cost exceeds step * budget + w * R1, R1 the whole grid's w = 1 cost."""
    from mission_planner.ellipse import budget_region
    from mission_planner.search import tree_walks

    psi, r = 0.05, ODD_REQUEST
    region = budget_region(danger.shape, r.goal, [(r.start, r.budget)])
    ((_, r1, _),) = tree_walks(danger, 1.0, 0.0, r.goal, [r.start])
    again = without_r1 = 0
    for w in sweep_weights(0.1)[1:]:
        step = (1.0 - w) * psi
        ((_, cost, length),) = tree_walks(danger, w, step, r.goal, [r.start], region)
        fits = length <= r.budget + BUDGET_EPS
        again += fits and cost > step * r.budget + w * r1
        without_r1 += fits and cost > step * r.budget
    assert again >= 2  # the maps were chosen for it: several weights are searched again
    assert without_r1 > again or danger is ODD_DANGER  # and R1 matters on the even one
    (ch,) = Planner(psi, prune=True, workers=1).choose(danger, [r])
    assert ch.searches == 11 + again


@pytest.mark.parametrize(("kw", "message"), [
    ({"search": "dijkstra"}, "unknown search 'dijkstra'"),
    ({"criterion": "time"}, "unknown criterion 'time'"),
])
def test_choose_names_an_unknown_search_or_criterion(kw, message: str) -> None:
    with pytest.raises(ValueError, match=f"^{message}$"):
        Planner(0.05, workers=1).choose(ODD_DANGER, [ODD_REQUEST], **kw)


def test_larac_requests_sharing_a_goal_get_what_they_get_alone() -> None:
    """LARAC's w = 1 searches of requests to one goal are shared (one goal tree over
    their ellipses); each request still gets its own answer: path, candidates, bound."""
    rng = np.random.default_rng(8)
    danger = rng.random((12, 12)) ** 2
    goal = (11, 6)
    reqs = [PlanRequest(s, goal, f * l_min(s, goal))
            for s, f in [((0, 0), 1.6), ((0, 11), 1.3), ((2, 5), 1.05), ((5, 0), 2.0)]]
    planner = Planner(0.05, workers=1)
    together = planner.choose(danger, reqs, search="larac")
    alone = [planner.choose(danger, [r], search="larac")[0] for r in reqs]
    assert [(c.chosen, c.candidates, c.lower_bound, c.searches) for c in together] == [
        (c.chosen, c.candidates, c.lower_bound, c.searches) for c in alone]
    # the shared w = 1 path was used: it fits the generous budgets and is the least risk
    fits = [c for c in together if c.chosen.w == 1.0]
    assert len(fits) >= 2


@pytest.mark.parametrize("cost_mode", ["linear", "survival"])
def test_choose_hands_bounded_requests_to_the_search_asked_for(cost_mode: str) -> None:
    """`search="exact"` is `exact_path` (risk) or LARAC (distance), `search="larac"` is
    LARAC, each with the planner's psi and cost mode; a fixed request with no w is the
    w = 1 path."""
    from mission_planner.exact import exact_path
    from mission_planner.larac import larac

    rng = np.random.default_rng(12)
    danger = rng.random((9, 9)) ** 2
    reqs = [PlanRequest((0, 0), (8, 7), 1.2 * l_min((0, 0), (8, 7))),
            PlanRequest((1, 8), (7, 0), 1.1 * l_min((1, 8), (7, 0)))]
    fixed = PlanRequest((0, 4), (8, 4), None)
    psi = 0.07
    planner = Planner(psi, cost_mode=cost_mode, workers=1)
    got = planner.choose(danger, [*reqs, fixed], search="exact")
    assert got[:2] == [exact_path(danger, r, psi, cost_mode) for r in reqs]
    assert got[2].chosen == planner.paths_at(danger, 1.0, [fixed])[0]
    assert got[2].chosen != planner.paths_at(danger, 0.0, [fixed])[0]
    assert planner.choose(danger, reqs, search="exact", criterion="distance") == [
        larac(danger, r, psi, cost_mode, "distance") for r in reqs]
    assert planner.choose(danger, reqs, search="larac", criterion="distance") == [
        larac(danger, r, psi, cost_mode, "distance", True) for r in reqs]
    assert planner.choose(danger, reqs, search="larac") == [
        larac(danger, r, psi, cost_mode, "risk", True) for r in reqs]


def test_planner_threads_follow_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    from mission_planner.sweep import THREADS_ENV, default_workers

    monkeypatch.setenv(THREADS_ENV, "1")
    assert default_workers() == 1
    assert Planner(0.01).workers == 1
    monkeypatch.setenv(THREADS_ENV, "3")
    assert default_workers() == 3
    monkeypatch.setenv(THREADS_ENV, "zero")
    assert default_workers() == max(1, min(4, os.cpu_count() or 1))
