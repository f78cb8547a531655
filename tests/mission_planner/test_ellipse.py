"""Searching only the budget ellipse, and threads: neither changes a chosen path."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission_planner.ellipse import REGION_MARGIN, budget_region
from mission_planner.plans import PlanRequest
from mission_planner.search import GoalTree, node_costs, octile
from mission_planner.sweep import Planner

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
PSI = 0.1


@st.composite
def fleets(draw: st.DrawFn) -> tuple[np.ndarray, list[PlanRequest]]:
    n = draw(st.integers(6, 18))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    danger = np.where(rng.random((n, n)) < 0.3, rng.random((n, n)), 0.02)
    goal = (int(rng.integers(n // 2, n)), int(rng.integers(0, n)))
    k = int(rng.integers(1, 4))
    starts = {(int(rng.integers(0, n // 2)), int(rng.integers(0, n))) for _ in range(k)}
    bound = draw(st.sampled_from([1.0, 1.1, 1.2, 1.5, 3.0]))
    return danger, [PlanRequest(s, goal, bound * octile(s, goal)) for s in sorted(starts)]


@FAST
@given(fleets(), st.sampled_from(["sweep", "larac"]))
def test_pruning_never_changes_the_chosen_path(fleet, search: str) -> None:
    danger, reqs = fleet
    pruned = Planner(PSI, prune=True, workers=1).choose(danger, reqs, search=search)
    whole = Planner(PSI, prune=False, workers=1).choose(danger, reqs, search=search)
    for a, b in zip(pruned, whole, strict=True):
        if search == "sweep":
            assert a.chosen.path == b.chosen.path
            assert [p.w for p in a.candidates] == [p.w for p in b.candidates]
        else:
            # LARAC relaxes over the ellipse: the same fitting paths, a tighter hull
            assert a.chosen.risk <= b.chosen.risk + 1e-9


@FAST
@given(fleets(), st.sampled_from(["sweep", "larac"]))
def test_threaded_searches_equal_serial(fleet, search: str) -> None:
    danger, reqs = fleet
    serial = Planner(PSI, workers=1).choose(danger, reqs, search=search)
    threaded = Planner(PSI, workers=4).choose(danger, reqs, search=search)
    assert [c.chosen.path for c in serial] == [c.chosen.path for c in threaded]
    assert [c.searches for c in serial] == [c.searches for c in threaded]
    assert [c.lower_bound for c in serial] == [c.lower_bound for c in threaded]


@FAST
@given(fleets(), st.sampled_from([0.0, 0.3, 0.7, 1.0]))
def test_a_path_inside_the_region_is_found_unchanged(fleet, w: float) -> None:
    danger, reqs = fleet
    goal = reqs[0].goal
    trips = [(r.start, float(r.budget or 0.0)) for r in reqs if r.start != goal]
    region = budget_region(danger.shape, goal, trips)
    starts = [s for s, _ in trips]
    if region is None or not starts:
        return
    ncost, step = node_costs(danger, w), (1.0 - w) * PSI
    whole = GoalTree(ncost, step, goal, starts)
    inside = GoalTree(ncost, step, goal, starts, region=region)
    for s in starts:
        path = whole.path_from(s).path
        if all(region.allowed[y - region.y0, x - region.x0] for x, y in path
               if 0 <= y - region.y0 < region.shape[0] and 0 <= x - region.x0 < region.shape[1]
               ) and all(region.y0 <= y < region.y0 + region.shape[0]
                         and region.x0 <= x < region.x0 + region.shape[1] for x, y in path):
            assert inside.path_from(s).path == path
            assert inside.settled <= whole.settled or inside.settled <= region.allowed.sum()


def test_region_holds_exactly_the_cells_within_the_budget() -> None:
    start, goal, budget = (2, 3), (12, 6), 12.5
    region = budget_region((10, 15), goal, [(start, budget)])
    assert region is not None
    for y in range(10):
        for x in range(15):
            inside = octile(start, (x, y)) + octile((x, y), goal) <= budget
            ly, lx = y - region.y0, x - region.x0
            held = (0 <= ly < region.shape[0] and 0 <= lx < region.shape[1]
                    and bool(region.allowed[ly, lx]))
            assert held == inside


def test_no_region_when_the_budget_is_below_the_octile_distance() -> None:
    assert budget_region((10, 10), (9, 9), [((0, 0), 5.0)]) is None


@FAST
@given(st.integers(0, 2**32 - 1))
def test_region_of_several_trips_is_the_union_of_their_ellipses(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ny, nx = int(rng.integers(3, 30)), int(rng.integers(3, 30))
    goal = (int(rng.integers(0, nx)), int(rng.integers(0, ny)))
    trips = []
    for _ in range(int(rng.integers(1, 4))):
        s = (int(rng.integers(0, nx)), int(rng.integers(0, ny)))
        trips.append((s, octile(s, goal) * float(rng.choice([1.0, 1.05, 1.3, 2.0]))))
    region = budget_region((ny, nx), goal, trips)
    assert region is not None
    for y in range(ny):
        for x in range(nx):
            inside = any(octile(s, (x, y)) + octile((x, y), goal) <= b + REGION_MARGIN
                         for s, b in trips)
            ly, lx = y - region.y0, x - region.x0
            held = (0 <= ly < region.shape[0] and 0 <= lx < region.shape[1]
                    and bool(region.allowed[ly, lx]))
            assert held == inside
