"""A* and the goal tree against a plain reference Dijkstra (MODEL.md section 5)."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission_planner.ellipse import budget_region
from mission_planner.search import (
    METHODS,
    GoalTree,
    Region,
    SearchResult,
    TreeStats,
    _tree_kernel,
    astar,
    bucket_plan,
    goal_tree_paths,
    node_costs,
    octile,
    tree_walks,
    warm_up,
)
from tests.mission_planner.reference_model import simple_paths

Cell = tuple[int, int]
MOVES = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)]
# the reference's own diagonal step, not the constant of the module under test
DIAGONAL = 1.4142135623730951  # sqrt(2) to double precision
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------- reference


def neighbours(cell: Cell, nx: int, ny: int) -> list[tuple[Cell, float]]:
    out = []
    for dx, dy in MOVES:
        x, y = cell[0] + dx, cell[1] + dy
        if 0 <= x < nx and 0 <= y < ny:
            out.append(((x, y), DIAGONAL if dx and dy else 1.0))
    return out


def edge_cost(ncost: np.ndarray, step: float, n: Cell, d: float) -> float:
    """C(m, n) = step * d(m, n) + ncost[n] (eq. 5 with the node part precomputed)."""
    return step * d + float(ncost[n[1], n[0]])


def ref_from(ncost: np.ndarray, step: float, src: Cell) -> dict[Cell, float]:
    """Plain heapq Dijkstra over the explicit 8-connected graph: least cost src -> cell."""
    ny, nx = ncost.shape
    dist = {src: 0.0}
    heap = [(0.0, src)]
    done: set[Cell] = set()
    while heap:
        d, c = heapq.heappop(heap)
        if c in done:
            continue
        done.add(c)
        for n, dd in neighbours(c, nx, ny):
            nd = d + edge_cost(ncost, step, n, dd)
            if nd < dist.get(n, math.inf):
                dist[n] = nd
                heapq.heappush(heap, (nd, n))
    return dist


def ref_to(ncost: np.ndarray, step: float, goal: Cell) -> np.ndarray:
    """Least cost cell -> goal for every cell (Dijkstra over the reversed edges)."""
    ny, nx = ncost.shape
    dist = np.full((ny, nx), math.inf)
    dist[goal[1], goal[0]] = 0.0
    heap = [(0.0, goal)]
    done: set[Cell] = set()
    while heap:
        d, c = heapq.heappop(heap)
        if c in done:
            continue
        done.add(c)
        for m, dd in neighbours(c, nx, ny):  # edge m -> c enters c
            nd = d + edge_cost(ncost, step, c, dd)
            if nd < dist[m[1], m[0]]:
                dist[m[1], m[0]] = nd
                heapq.heappush(heap, (nd, m))
    return dist


def path_cost(ncost: np.ndarray, step: float, path: list[Cell]) -> tuple[float, float]:
    cost = length = 0.0
    for a, b in zip(path, path[1:], strict=False):
        d = DIAGONAL if a[0] != b[0] and a[1] != b[1] else 1.0
        cost += edge_cost(ncost, step, b, d)
        length += d
    return cost, length


def assert_valid(path: list[Cell], start: Cell, goal: Cell, shape: tuple[int, int]) -> None:
    assert path[0] == start and path[-1] == goal
    ny, nx = shape
    for a, b in zip(path, path[1:], strict=False):
        assert max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1, (a, b)
        assert 0 <= b[0] < nx and 0 <= b[1] < ny
    assert len(set(path)) == len(path)


def close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


# ----------------------------------------------------------------------------- strategies


@st.composite
def problems(draw: st.DrawFn, max_side: int = 9, zeros: bool = True):
    nx = draw(st.integers(1, max_side))
    ny = draw(st.integers(1, max_side))
    if nx * ny == 1:
        nx = 2
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["uniform", "levels", "sparse"]))
    if kind == "uniform":
        danger = rng.random((ny, nx))
    elif kind == "levels":  # few distinct values: many exact ties
        danger = rng.choice([0.0, 0.25, 0.5, 1.0] if zeros else [0.25, 0.5, 1.0], (ny, nx))
    else:  # mostly safe cells, a few dangerous ones
        danger = np.where(rng.random((ny, nx)) < 0.2, rng.random((ny, nx)),
                          0.0 if zeros else 1e-3)
    w = draw(st.sampled_from([0.0, 0.5, 1.0]) | st.floats(0.0, 1.0))
    psi = draw(st.sampled_from([1.0, 0.05]) | st.floats(1e-3, 2.0))
    mode = draw(st.sampled_from(["linear", "survival"]))
    cells = st.tuples(st.integers(0, nx - 1), st.integers(0, ny - 1))
    start = draw(cells)
    goal = draw(cells.filter(lambda c: c != start))
    return node_costs(danger, w, mode), (1.0 - w) * psi, start, goal, danger, w, mode


# ----------------------------------------------------------------------------- A*


@FAST
@given(problems())
def test_astar_cost_equals_reference_dijkstra(prob) -> None:
    ncost, step, start, goal, *_ = prob
    res = astar(ncost, step, start, goal)
    ref = ref_from(ncost, step, start)[goal]
    assert close(res.cost, ref)
    assert_valid(res.path, start, goal, ncost.shape)
    cost, length = path_cost(ncost, step, res.path)
    assert close(cost, res.cost) and close(length, res.length)


@FAST
@given(problems())
def test_goal_tree_cost_equals_astar_and_reference(prob) -> None:
    ncost, step, start, goal, *_ = prob
    res = GoalTree(ncost, step, goal, [start]).path_from(start)
    assert close(res.cost, astar(ncost, step, start, goal).cost)
    assert close(res.cost, ref_from(ncost, step, start)[goal])
    assert_valid(res.path, start, goal, ncost.shape)
    cost, length = path_cost(ncost, step, res.path)
    assert close(cost, res.cost) and close(length, res.length)


@pytest.mark.parametrize("method", [None, *METHODS[1:]])
@pytest.mark.parametrize("mode", ["linear", "survival"])
def test_whole_grid_tree_matches_reference_everywhere(method: str | None, mode: str) -> None:
    rng = np.random.default_rng(3)
    danger = rng.random((17, 23)) * (rng.random((17, 23)) < 0.5)
    for w in (0.0, 0.3, 0.9, 1.0):
        ncost, step = node_costs(danger, w, mode), (1.0 - w) * 0.1
        tree = GoalTree(ncost, step, (20, 3), None, method=method)
        ref = ref_to(ncost, step, (20, 3))
        assert np.allclose(tree.dist, ref, rtol=1e-9, atol=1e-12)
        assert tree.settled == 17 * 23


def test_start_equals_goal_is_an_empty_trip() -> None:
    ncost = np.full((4, 4), 0.3)
    res = astar(ncost, 1.0, (2, 2), (2, 2))
    assert res.path == [(2, 2)] and res.cost == 0.0 and res.length == 0.0
    tree = GoalTree(ncost, 1.0, (2, 2), [(2, 2)])
    assert tree.path_from((2, 2)).path == [(2, 2)]


# ----------------------------------------------------------------------------- w = 0, ties


@FAST
@given(problems())
def test_w0_paths_have_the_octile_length(prob) -> None:
    _, _, start, goal, danger, _, mode = prob
    ncost = node_costs(danger, 0.0, mode)
    assert not ncost.any()
    want = octile(start, goal)
    assert math.isclose(astar(ncost, 0.7, start, goal).length, want, rel_tol=1e-12)
    res = GoalTree(ncost, 0.7, goal, [start]).path_from(start)
    assert math.isclose(res.length, want, rel_tol=1e-12)


@FAST
@given(problems())
def test_same_input_gives_the_same_path(prob) -> None:
    ncost, step, start, goal, *_ = prob
    assert astar(ncost, step, start, goal) == astar(ncost.copy(), step, start, goal)
    a = GoalTree(ncost, step, goal, [start]).path_from(start)
    b = GoalTree(ncost.copy(), step, goal, [start]).path_from(start)
    assert a == b


def test_ties_on_a_uniform_grid_take_the_lower_index_neighbour() -> None:
    # (0,0) -> (2,1): straight-then-diagonal and diagonal-then-straight tie exactly in cost
    # and length; the documented rule takes the neighbour of lower index y * nx + x.
    ncost = np.zeros((3, 3))
    assert astar(ncost, 1.0, (0, 0), (2, 1)).path == [(0, 0), (1, 0), (2, 1)]
    assert GoalTree(ncost, 1.0, (2, 1), [(0, 0)]).path_from((0, 0)).path == [
        (0, 0), (1, 0), (2, 1)]
    # mirrored: from the top row the lower-index neighbour is the diagonal one
    assert GoalTree(ncost, 1.0, (2, 1), [(0, 2)]).path_from((0, 2)).path == [
        (0, 2), (1, 1), (2, 1)]


def test_w1_prefers_the_shorter_of_equally_safe_paths() -> None:
    # zero danger everywhere: every path costs 0 at w = 1; the length tie-break gives the
    # straight line, not a detour
    ncost = node_costs(np.zeros((5, 9)), 1.0)
    for method in (None, "heap"):
        res = GoalTree(ncost, 0.0, (8, 2), [(0, 2)], method=method).path_from((0, 2))
        assert res.length == 8.0 and res.cost == 0.0
        assert res.path == [(x, 2) for x in range(9)]
    assert astar(ncost, 0.0, (0, 2), (8, 2)).length == 8.0


# ----------------------------------------------------------------------------- grouping


@st.composite
def fleets(draw: st.DrawFn):
    ncost, step, start, goal, *_ = draw(problems(max_side=12))
    ny, nx = ncost.shape
    cells = st.tuples(st.integers(0, nx - 1), st.integers(0, ny - 1))
    others = draw(st.lists(cells, min_size=1, max_size=6))
    return ncost, step, start, goal, others


@FAST
@given(fleets(), st.sampled_from([None, "bucket+heap", "heap"]))
def test_path_is_the_same_alone_or_with_other_starts(fleet, method) -> None:
    ncost, step, start, goal, others = fleet
    alone = GoalTree(ncost, step, goal, [start], method=method).path_from(start)
    together = GoalTree(ncost, step, goal, [*others, start], method=method).path_from(start)
    assert alone.path == together.path and alone.cost == together.cost
    assert alone.length == together.length


@pytest.mark.parametrize("w", [0.0, 0.5, 1.0])
def test_fleet_paths_match_solo_paths_on_a_tie_rich_grid(w: float) -> None:
    # few danger levels and a safe zone: exact ties everywhere, zero-cost edges at w = 1
    rng = np.random.default_rng(12)
    danger = rng.choice([0.0, 0.1, 0.5], (48, 48), p=[0.5, 0.4, 0.1])
    danger[10:30, 5:25] = 0.0
    ncost, step, goal = node_costs(danger, w), (1.0 - w) * 0.1, (47, 20)
    starts = [(int(x), int(y)) for x, y in rng.integers(0, 48, (12, 2))]
    fleet = GoalTree(ncost, step, goal, starts)
    for s in starts:
        solo = GoalTree(ncost, step, goal, [s])
        assert solo.settled <= fleet.settled
        assert solo.path_from(s) == SearchResult(fleet.path_from(s).path, fleet.path_from(s).cost,
                                                 fleet.path_from(s).length, solo.settled)


@FAST
@given(fleets())
def test_every_queue_method_gives_the_same_paths(fleet) -> None:
    ncost, step, start, goal, others = fleet
    starts = [start, *others]
    base = GoalTree(ncost, step, goal, starts, method="heap")
    for method in METHODS[:-1]:
        try:
            tree = GoalTree(ncost, step, goal, starts, method=method)
        except ValueError:
            assert method == "bucket"  # pure FIFO refused: zero-cost or cheap edges
            continue
        for s in starts:
            a, b = tree.path_from(s), base.path_from(s)
            assert a.path == b.path and close(a.cost, b.cost)


def test_zero_cost_edges_at_w1_use_the_hot_bucket_variant() -> None:
    danger = np.zeros((8, 8))
    danger[3, 2:6] = 0.5
    ncost = node_costs(danger, 1.0)
    assert GoalTree(ncost, 0.0, (7, 7), [(0, 0)]).method == "bucket/hot"
    assert GoalTree(node_costs(danger, 0.5), 0.05, (7, 7), [(0, 0)]).method == "bucket"
    with pytest.raises(ValueError):
        bucket_plan(ncost, 0.0, "bucket")


def test_goal_tree_paths_serves_every_start() -> None:
    rng = np.random.default_rng(5)
    ncost = node_costs(rng.random((12, 12)), 0.6)
    starts = [(0, 0), (11, 0), (0, 11), (3, 7)]
    for s, res in zip(starts, goal_tree_paths(ncost, 0.04, (6, 6), starts), strict=True):
        assert close(res.cost, astar(ncost, 0.04, s, (6, 6)).cost)
        assert_valid(res.path, s, (6, 6), ncost.shape)


def test_path_array_is_the_path_as_an_array() -> None:
    rng = np.random.default_rng(2)
    ncost = node_costs(rng.random((9, 7)), 0.5)
    tree = GoalTree(ncost, 0.1, (6, 8), [(0, 0)])
    xy = tree.path_array((0, 0))
    assert xy.shape[1] == 2 and [tuple(c) for c in xy.tolist()] == tree.path_from((0, 0)).path


def test_unsettled_and_outside_cells_are_refused() -> None:
    ncost = np.full((1, 50), 0.1)
    tree = GoalTree(ncost, 1.0, (0, 0), [(2, 0)])  # stops once (2, 0) is settled
    assert tree.is_settled((2, 0)) and not tree.is_settled((40, 0))
    assert not tree.is_settled((-1, 0)) and not tree.is_settled((0, 1))
    assert tree.settled < 50
    with pytest.raises(ValueError, match="not settled"):
        tree.path_from((40, 0))
    with pytest.raises(ValueError, match="outside"):
        tree.path_from((50, 0))
    with pytest.raises(ValueError, match="outside"):
        astar(ncost, 1.0, (0, 0), (0, 1))


def test_negative_or_infinite_costs_are_refused() -> None:
    nan = np.zeros((3, 3))
    nan[1, 1] = np.nan
    for ncost, step in ((np.full((3, 3), -0.1), 1.0), (np.full((3, 3), np.inf), 1.0),
                        (np.zeros((3, 3)), -0.5), (nan, 1.0)):
        with pytest.raises(ValueError, match="non-negative"):
            astar(ncost, step, (0, 0), (2, 2))
        with pytest.raises(ValueError, match="non-negative"):
            GoalTree(ncost, step, (2, 2), [(0, 0)])


def test_kernel_reports_overflow_and_the_tree_retries() -> None:
    rng = np.random.default_rng(9)
    ncost = node_costs(rng.random((40, 40)), 0.5)
    plan = bucket_plan(ncost.ravel(), 0.05)
    *_, status = _tree_kernel(40, 40, ncost.ravel(), 0.05, 0, np.array([1599]), plan.width,
                              plan.nslots, plan.mode, plan.cheap, 9, 16, ncost.ravel(), 0.0,
                              np.zeros(0, dtype=np.uint8))
    assert status != 0
    res = GoalTree(ncost, 0.05, (0, 0), [(39, 39)]).path_from((39, 39))
    assert close(res.cost, ref_from(ncost, 0.05, (39, 39))[(0, 0)])


# ----------------------------------------------------------------------------- survival


@pytest.mark.parametrize("seed", range(4))
def test_survival_w1_gives_the_safest_path(seed: int) -> None:
    rng = np.random.default_rng(seed)
    danger = rng.random((3, 3)) ** 2
    danger[1, 1] = 1.0  # clamped to 1 - 1e-12: finite but prohibitive
    ncost = node_costs(danger, 1.0, "survival")
    assert np.isfinite(ncost).all()

    def safety(p: list[Cell]) -> float:
        return float(np.prod([1.0 - danger[y, x] for x, y in p[1:]]))

    best = max(safety(p) for p in simple_paths((0, 0), (2, 2), 3, 3))
    for res in (astar(ncost, 0.0, (0, 0), (2, 2)),
                GoalTree(ncost, 0.0, (2, 2), [(0, 0)]).path_from((0, 0))):
        assert math.isclose(safety(res.path), best, rel_tol=1e-12)


def test_linear_w1_is_only_an_approximation_of_safety() -> None:
    # every path crosses columns 1 and 2: the least linear sum is 0.0 + 0.95 (south), the
    # greatest safety 0.45 * 0.45 (north): eq. 5's sum is only the small-P approximation
    danger = np.array([[0.0, 0.55, 0.55, 0.0],
                       [0.0, 1.0, 1.0, 0.0],
                       [0.0, 0.0, 0.95, 0.0]])
    lin = astar(node_costs(danger, 1.0, "linear"), 0.0, (0, 1), (3, 1))
    sur = astar(node_costs(danger, 1.0, "survival"), 0.0, (0, 1), (3, 1))
    assert lin.path != sur.path

    def s(p: list[Cell]) -> float:
        return float(np.prod([1.0 - danger[y, x] for x, y in p[1:]]))

    assert s(sur.path) > s(lin.path)


# ----------------------------------------------------------------------------- misc


def test_node_costs_modes() -> None:
    danger = np.array([[0.0, 0.5, 1.0]])
    assert np.array_equal(node_costs(danger, 0.5), [[0.0, 0.25, 0.5]])
    sur = node_costs(danger, 1.0, "survival")
    assert sur[0, 0] == 0.0 and math.isclose(sur[0, 1], math.log(2.0))
    assert math.isclose(sur[0, 2], -math.log(1e-12), rel_tol=1e-6)
    with pytest.raises(ValueError):
        node_costs(danger, 1.0, "quadratic")


def test_octile() -> None:
    assert octile((0, 0), (3, 1)) == pytest.approx(2 + math.sqrt(2.0), abs=1e-12)
    assert octile((5, 5), (5, 5)) == 0.0
    assert all(octile(a, b) == octile(b, a)
               for a, b in itertools.product([(0, 0), (2, 7), (9, 1)], repeat=2))


def test_warm_up_compiles_every_kernel() -> None:
    """After warm_up, a real search compiles nothing new: every kernel it needs is ready."""
    import numba.core.registry

    import mission_planner.search as search

    warm_up()
    kernels = {name: f for name, f in vars(search).items()
               if isinstance(f, numba.core.registry.CPUDispatcher)}
    before = {name: len(f.signatures) for name, f in kernels.items()}
    assert sum(before.values()) > 0
    ncost = node_costs(np.random.default_rng(1).random((7, 9)), 0.5, "linear")
    astar(ncost, 0.3, (0, 0), (8, 6))
    for method in METHODS:
        GoalTree(ncost, 0.3, (8, 6), [(0, 0), (3, 2)], method=method).path_from((3, 2))
    assert {name: len(f.signatures) for name, f in kernels.items()} == before


# ----------------------------------------------------------------------------- tree_walks


def _region_for(draw: st.DrawFn, shape: tuple[int, int], start: Cell, goal: Cell):
    slack = draw(st.sampled_from([None, 1.0, 1.2, 2.0]))
    if slack is None:
        return None
    return budget_region(shape, goal, [(start, slack * octile(start, goal) + 0.5)])


@FAST
@given(problems(), st.data())
def test_tree_walks_cost_equals_reference_dijkstra_inside_the_region(prob, data) -> None:
    ncost, step, start, goal, danger, w, mode = prob
    region = _region_for(data.draw, danger.shape, start, goal)
    ((xy, cost, length),) = tree_walks(danger, w, step, goal, [start], region, mode)
    masked = ncost.copy()
    if region is not None:   # the reference may only enter the region's allowed cells
        inside = np.zeros(danger.shape, dtype=bool)
        h, wd = region.shape
        inside[region.y0:region.y0 + h, region.x0:region.x0 + wd] = region.allowed
        masked[~inside] = math.inf
    assert close(cost, float(ref_to(masked, step, goal)[start[1], start[0]]))
    path = [(int(x), int(y)) for x, y in xy]
    assert_valid(path, start, goal, danger.shape)
    pc, pl = path_cost(masked, step, path)
    assert close(pc, cost) and close(pl, length)


@FAST
@given(problems(), st.data(), st.booleans())
def test_tree_walks_give_the_goal_trees_paths(prob, data, tie_to_risk: bool) -> None:
    ncost, step, start, goal, danger, w, mode = prob
    region = _region_for(data.draw, danger.shape, start, goal)
    frozen = danger.copy()
    frozen.setflags(write=False)
    sec = node_costs(danger, 1.0, mode) if tie_to_risk else None
    tree = GoalTree(ncost, step, goal, [start], region=region, sec=sec)
    ((xy, cost, length),) = tree_walks(frozen, w, step, goal, [start], region, mode,
                                       tie_to_risk)
    want_xy, want_cost, want_length = tree.walk(start)
    assert np.array_equal(xy, want_xy)
    assert cost == want_cost and length == want_length


def test_tree_walks_reuse_their_arrays_without_leftovers() -> None:
    rng = np.random.default_rng(4)
    big, small = rng.random((30, 40)), rng.random((7, 9))
    runs = [(big, (38, 27), [(0, 0), (5, 20)]), (small, (0, 0), [(8, 6)]),
            (big, (1, 1), [(39, 29)])]
    fresh = [[t.walk(s) for s in starts] for d, g, starts in runs
             for t in [GoalTree(node_costs(d, 0.4), 0.06, g, starts)]]
    for _ in range(2):   # the second round reuses the pooled arrays of the first
        got = [tree_walks(d, 0.4, 0.06, g, starts) for d, g, starts in runs]
        for a, b in zip(got, fresh, strict=True):
            for (xa, ca, la), (xb, cb, lb) in zip(a, b, strict=True):
                assert np.array_equal(xa, xb) and ca == cb and la == lb


def test_tree_walks_reject_a_start_outside_the_region() -> None:
    region = budget_region((10, 10), (9, 9), [((5, 5), 6.0)])
    with pytest.raises(ValueError, match="outside"):
        tree_walks(np.zeros((10, 10)), 0.5, 0.5, (9, 9), [(0, 0)], region)


def test_tree_walks_rerun_with_more_room_when_the_queue_overflows(monkeypatch) -> None:
    from mission_planner import search

    rng = np.random.default_rng(9)
    danger = rng.random((40, 40))
    tiny = search._Workspace(42 * 42)
    tiny.room(9, 16)   # far too few chunks and heap entries: the kernel reports overflow
    monkeypatch.setattr(search, "_POOL", [tiny])
    ((xy, cost, length),) = tree_walks(danger, 0.5, 0.05, (0, 0), [(39, 39)])
    assert len(tiny.cnext) > 9   # it grew
    want = GoalTree(node_costs(danger, 0.5), 0.05, (0, 0), [(39, 39)]).walk((39, 39))
    assert np.array_equal(xy, want[0]) and (cost, length) == want[1:]


# ----------------------------------------------------------------------------- directed trees


@st.composite
def directed_problems(draw: st.DrawFn):
    """A problem with one to four starts (the heuristic is used for one) and, sometimes,
    a window without a mask (a lazy search with an offset into the danger map)."""
    ncost, step, start, goal, danger, w, mode = draw(problems(max_side=14))
    ny, nx = danger.shape
    cells = st.tuples(st.integers(0, nx - 1), st.integers(0, ny - 1))
    starts = [start, *draw(st.lists(cells, max_size=3))]
    region = None
    if draw(st.booleans()):
        xs = [c[0] for c in (*starts, goal)]
        ys = [c[1] for c in (*starts, goal)]
        x0, y0 = draw(st.integers(0, min(xs))), draw(st.integers(0, min(ys)))
        x1, y1 = draw(st.integers(max(xs), nx - 1)), draw(st.integers(max(ys), ny - 1))
        region = Region(x0, y0, np.ones((y1 - y0 + 1, x1 - x0 + 1), dtype=bool))
    return ncost, step, starts, goal, danger, w, mode, region


@FAST
@given(directed_problems(), st.booleans())
def test_directed_tree_gives_the_plain_trees_paths(prob, tie_to_risk: bool) -> None:
    ncost, step, starts, goal, danger, w, mode, region = prob
    frozen = danger.copy()
    frozen.setflags(write=False)
    stats = TreeStats()
    got = tree_walks(frozen, w, step, goal, starts, region, mode, tie_to_risk, stats=stats)
    plain = tree_walks(danger, w, step, goal, starts, region, mode, tie_to_risk, directed=False)
    sec = node_costs(danger, 1.0, mode) if tie_to_risk else None
    tree = GoalTree(ncost, step, goal, starts, region=region, sec=sec)
    for s, (xy, cost, length), (pxy, pcost, plength) in zip(starts, got, plain, strict=True):
        want_xy, want_cost, want_length = tree.walk(s)
        assert np.array_equal(xy, want_xy) and np.array_equal(pxy, want_xy)
        assert cost == want_cost == pcost and length == want_length == plength
    assert stats.lazy
    if len(starts) > 1 or step == 0.0:
        assert not stats.directed


def test_directed_tree_settles_fewer_cells_than_the_plain_one() -> None:
    rng = np.random.default_rng(3)
    danger = rng.random((120, 160)) * 0.02
    directed, plain = TreeStats(), TreeStats()
    a = tree_walks(danger, 0.5, 0.01, (150, 60), [(10, 60)], stats=directed)
    b = tree_walks(danger, 0.5, 0.01, (150, 60), [(10, 60)], stats=plain, directed=False)
    assert np.array_equal(a[0][0], b[0][0]) and a[0][1:] == b[0][1:]
    assert directed.directed and not plain.directed
    assert directed.settled < 0.6 * plain.settled


def test_two_starts_search_in_the_plain_order() -> None:
    stats = TreeStats()
    tree_walks(np.full((20, 20), 0.1), 0.5, 0.1, (19, 19), [(0, 0), (0, 19)], stats=stats)
    assert not stats.directed and stats.settled > 0


def test_lazy_and_masked_searches_share_a_workspace_without_leftovers(monkeypatch) -> None:
    from mission_planner import search

    monkeypatch.setattr(search, "_POOL", [])
    rng = np.random.default_rng(21)
    big, small = rng.random((40, 50)), rng.random((9, 7))
    masked = budget_region(big.shape, (45, 30), [((5, 5), 70.0)])
    window = Region(3, 2, np.ones((30, 40), dtype=bool))
    runs = [  # whole grid (most cells touched: restored by one pass), a masked window
        (big, (49, 39), [(0, 0)], None),       # (written whole), an unmasked window at an
        (big, (45, 30), [(5, 5)], masked),     # offset, a near start (few cells touched:
        (big, (20, 20), [(30, 25)], window),   # restored cell by cell), another shape
        (big, (10, 10), [(11, 11)], None),
        (small, (0, 0), [(6, 8), (3, 1), (0, 8)], None),
        (big, (49, 39), [(0, 0)], None),
    ]
    for _ in range(2):
        for danger, goal, starts, region in runs:
            got = tree_walks(danger, 0.4, 0.06, goal, starts, region)
            tree = GoalTree(node_costs(danger, 0.4), 0.06, goal, starts, region=region)
            for s, (xy, cost, length) in zip(starts, got, strict=True):
                want = tree.walk(s)
                assert np.array_equal(xy, want[0]) and (cost, length) == want[1:]
    assert len(search._POOL) == 1   # one workspace served every search


@pytest.mark.parametrize("w", [0.2, 0.5, 0.9])
def test_directed_tree_is_exact_through_free_corridors(w: float) -> None:
    # zero-danger corridors: steps toward a start raise dist + h by the slack alone
    rng = np.random.default_rng(30)
    danger = rng.choice([0.0, 0.1, 0.5], (64, 64), p=[0.5, 0.4, 0.1])
    danger[10:54, 20:24] = 0.0
    danger[30:34, 0:64] = 0.0
    goal = (63, 40)
    for _ in range(12):
        starts = [(int(x), int(y)) for x, y in rng.integers(0, 64, (1, 2))]
        got = tree_walks(danger, w, (1.0 - w) * 0.1, goal, starts)
        want = tree_walks(danger, w, (1.0 - w) * 0.1, goal, starts, directed=False)
        for (xy, cost, length), (wxy, wcost, wlength) in zip(got, want, strict=True):
            assert np.array_equal(xy, wxy) and cost == wcost and length == wlength
