"""Bound-mode searches: quality against the sweep, one UAV on one core, and scaling.

- Quality: over random (scenario, belief, budget) cases, the danger sum of the path the
  11-weight sweep chooses against LARAC's and the exact search's: how often and by how
  much each is better, and that neither is ever worse; LARAC's searches and its gap to
  the exact optimum.
- One UAV at 1024 x 1024 (what one companion computer does): danger map + LARAC, one
  thread (target under 100 ms), next to the sweep on one thread.
- Scaling: one fleet replan (10 UAVs, bound 1.2, the synthetic case of bench_search) from
  64^2 to 4096^2, time and peak RSS per cell, each measured in a fresh process, next to
  the scipy csgraph sweep and a plain numba heap Dijkstra sweep.
- Trees: the fixed-w goal trees of `simulate large --w 0.5`, directed toward their starts
  (the default) against the plain Dijkstra order in the same run (same paths): cells
  settled and CPU time, for one and two UAVs at several points of the crossing.

Run: `python -m benchmarks planner` (several minutes; more at 4096^2);
`python -m benchmarks.bench_planner part trees` for the trees alone (about a minute).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.bench_search import (
    BOUND,
    W_STEP,
    ScipySweep,
    _synthetic,
    _timed,
    fresh_danger,
    make_case,
    peak_rss_mb,
    replan_scipy,
)
from mission_planner.habitat import Belief, sense_block, uniform_psi
from mission_planner.scenario import Cell, Grid, Threat, load_scenario
from mission_planner.search import GoalTree, TreeStats, node_costs, octile, tree_walks, warm_up
from mission_planner.sweep import PathPlan, Planner, PlanRequest, select, sweep_weights

QUALITY_CASES = 240
SCALING = (64, 128, 256, 512, 1024, 2048, 4096)
SCIPY_UP_TO = 1024   # its CSR graph of 8 edges per cell: 2.5 GB at 4096^2
HEAP_UP_TO = 2048
REPO = Path(__file__).resolve().parents[1]


def _random_case(rng: np.random.Generator) -> tuple[np.ndarray, PlanRequest, float]:
    n = int(rng.integers(16, 41))
    density = float(rng.choice([0.01, 0.02, 0.04]))
    k = max(2, int(density * n * n))
    agents = tuple(sorted({(int(x), int(y)) for x, y in rng.integers(0, n, (k, 2))}))
    grid = Grid(n, n, 10.0, 47.0, 8.0)
    threat = Threat(len(agents), agents=agents, agent_strengths=(0.5,) * len(agents))
    truth = np.zeros((n, n), dtype=bool)
    for x, y in agents:
        truth[y, x] = True
    belief = Belief(grid, threat)
    for x, y in rng.integers(0, n, (int(rng.integers(0, n * n // 12 + 1)), 2)):
        belief.observe(sense_block((int(x), int(y)), truth))
    while True:
        a = (int(rng.integers(0, n)), int(rng.integers(0, n)))
        b = (int(rng.integers(0, n)), int(rng.integers(0, n)))
        if octile(a, b) >= n / 2:
            break
    bound = float(rng.choice([1.02, 1.05, 1.1, 1.2, 1.3, 1.5]))
    return belief.danger(), PlanRequest(a, b, bound * octile(a, b)), uniform_psi(grid, threat)


def bench_quality() -> None:
    rng = np.random.default_rng(2026)
    rows: dict[str, list[float]] = {"larac": [], "exact": []}
    rel: dict[str, list[float]] = {"larac": [], "exact": []}
    searches: list[int] = []
    gaps: list[float] = []
    bound_gaps: list[float] = []
    for _ in range(QUALITY_CASES):
        danger, req, psi = _random_case(rng)
        planner = Planner(psi, workers=1)
        (sw,) = planner.choose(danger, [req], search="sweep")
        (la,) = planner.choose(danger, [req], search="larac")
        (ex,) = planner.choose(danger, [req], search="exact")
        for name, c in (("larac", la), ("exact", ex)):
            d = sw.chosen.danger_sum - c.chosen.danger_sum
            rows[name].append(d)
            rel[name].append(d / sw.chosen.danger_sum if sw.chosen.danger_sum > 0 else 0.0)
        searches.append(la.searches)
        gaps.append(la.chosen.danger_sum - ex.chosen.danger_sum)
        if la.lower_bound is not None:
            bound_gaps.append(ex.chosen.risk - la.lower_bound)
    n = QUALITY_CASES
    for name in ("larac", "exact"):
        d = np.array(rows[name])
        r = np.array(rel[name])
        better = d > 1e-9
        worse = d < -1e-9
        print(f"quality {name:>5} vs sweep over {n} cases: better in {better.sum()}"
              f" ({100 * better.mean():.1f}%), equal in {n - better.sum() - worse.sum()},"
              f" worse in {worse.sum()}; when better: danger sum lower by mean"
              f" {d[better].mean() if better.any() else 0:.4f} (mean"
              f" {100 * r[better].mean() if better.any() else 0:.1f}%, max"
              f" {100 * r.max():.1f}%)", flush=True)
    g = np.array(gaps)
    print(f"larac: {np.mean(searches):.2f} searches per replan (max {max(searches)}; the"
          f" sweep makes {len(sweep_weights(W_STEP))}); optimal (= exact) in"
          f" {(g <= 1e-9).sum()}/{n}; mean excess over exact {g.mean():.4f}; exact minus the"
          f" reported lower bound: mean {np.mean(bound_gaps):.4f}, max {np.max(bound_gaps):.4f}"
          f" (never negative: {min(bound_gaps) >= -1e-9})", flush=True)


def _split(case_belief: Belief, truth: np.ndarray, req: PlanRequest, psi: float, search: str,
           rng: np.random.Generator) -> dict[str, float]:
    """One replan timed by part: observation, danger map, plan; within the plan the
    searches (`tree_walks`, path walks included) and the budget ellipses."""
    import mission_planner.larac as larac_mod
    import mission_planner.sweep as sweep_mod

    spent = {"searches": 0.0, "ellipse": 0.0}

    def timing(fn: Callable[..., Any], key: str) -> Callable[..., Any]:
        def wrapped(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[key] += time.perf_counter() - t0
        return wrapped

    saved = [(m, name, getattr(m, name)) for m in (larac_mod, sweep_mod)
             for name in ("tree_walks", "budget_region")]
    for m, name, fn in saved:
        setattr(m, name, timing(fn, "searches" if name == "tree_walks" else "ellipse"))
    try:
        x, y = rng.integers(0, case_belief.grid.nx, 2)
        t0 = time.perf_counter()
        case_belief.observe(sense_block((int(x), int(y)), truth))
        t1 = time.perf_counter()
        danger = case_belief.danger()
        t2 = time.perf_counter()
        Planner(psi, workers=1).choose(danger, [req], search=search)
        t3 = time.perf_counter()
    finally:
        for m, name, fn in saved:
            setattr(m, name, fn)
    return {"observe": t1 - t0, "danger": t2 - t1, "plan": t3 - t2, **spent}


def _cpu_timed(fn: Callable[[], None], repeats: int) -> float:
    """Least CPU time of `repeats` runs: on a shared machine, closer to what one free
    core takes than the wall time (the search is single-threaded here)."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def bench_single() -> None:
    """What an agent does on a new observation: the belief's danger map, then one plan."""
    case = make_case(1024)
    truth = np.zeros((case.belief.grid.ny, case.belief.grid.nx), dtype=bool)
    for x, y in case.belief.threat.agents:
        truth[y, x] = True
    rng = np.random.default_rng(5)
    for req in (case.requests[0], case.requests[len(case.requests) // 2]):
        for search in ("larac", "sweep"):
            def one(search: str = search, req: PlanRequest = req) -> None:
                x, y = rng.integers(0, case.belief.grid.nx, 2)
                case.belief.observe(sense_block((int(x), int(y)), truth))
                Planner(case.psi, workers=1).choose(case.belief.danger(), [req],
                                                    search=search)
            t = _timed(one, 3)
            cpu = _cpu_timed(one, 3)
            parts = [_split(case.belief, truth, req, case.psi, search, rng) for _ in range(3)]
            best = {k: min(p[k] for p in parts) for k in parts[0]}
            print(f"single UAV {case.name} from {req.start} (budget {req.budget:.0f}), one"
                  f" thread, {search:>5}: {t * 1e3:7.1f} ms (observation, danger map, plan;"
                  f" target < 100 ms; CPU time {cpu * 1e3:.1f} ms); by part (best of 3):"
                  f" observation {best['observe'] * 1e3:.1f}, danger map"
                  f" {best['danger'] * 1e3:.1f}, plan {best['plan'] * 1e3:.1f} ms, of which"
                  f" searches {best['searches'] * 1e3:.1f}"
                  f" and ellipses {best['ellipse'] * 1e3:.1f} ms", flush=True)


def _heap_sweep(danger: np.ndarray, psi: float, reqs: list[PlanRequest]) -> list[PathPlan]:
    per_w = []
    goal = reqs[0].goal
    starts = [r.start for r in reqs]
    for w in sweep_weights(W_STEP):
        tree = GoalTree(node_costs(danger, w), (1.0 - w) * psi, goal, starts, method="heap")
        plans = []
        for r in reqs:
            res = tree.path_from(r.start)
            xy = tree.path_array(r.start)[1:]
            p = danger[xy[:, 1], xy[:, 0]]
            plans.append(PathPlan(w, res.path, res.length, float(p.sum()), res.cost,
                                  float(np.prod(1.0 - p))))
        per_w.append(plans)
    return [select([p[j] for p in per_w], r.budget, "risk").chosen for j, r in enumerate(reqs)]


def _scaling_case(n: int) -> tuple[Belief, list[PlanRequest], float]:
    grid, threat, starts, goal = _synthetic(n)
    truth = np.zeros((n, n), dtype=bool)
    for x, y in threat.agents:
        truth[y, x] = True
    belief = Belief(grid, threat)
    rng = np.random.default_rng(11)
    for x, y in rng.integers(0, n, (max(1, n * n // 1000), 2)):
        belief.observe(sense_block((int(x), int(y)), truth))
    reqs = []
    for s in starts:
        c: Cell = (s[0] + n // 10, s[1])
        for y in range(-1, 2):
            belief.observe(sense_block((c[0], c[1] + y), truth))
        flown = float(n // 10)
        reqs.append(PlanRequest(c, goal, BOUND * octile(s, goal) - flown))
    return belief, reqs, uniform_psi(grid, threat)


def _scaling_child(n: int, method: str) -> dict[str, float]:
    warm_up()
    belief, reqs, psi = _scaling_case(n)
    base = peak_rss_mb()
    t0 = time.perf_counter()
    if method in ("larac", "sweep"):
        danger = fresh_danger(belief)
        Planner(psi).choose(danger, reqs, search=method)
    elif method == "heap":
        _heap_sweep(fresh_danger(belief), psi, reqs)
    else:
        sc = ScipySweep(n, n)
        t0 = time.perf_counter()   # the graph is built once per grid: not part of a replan
        from benchmarks.bench_search import Case
        replan_scipy(Case("s", belief, reqs, psi), sc)
    return {"s": time.perf_counter() - t0, "peak_mb": peak_rss_mb(), "base_mb": base}


def bench_scaling() -> None:
    print("scaling, one fleet replan (10 UAVs, bound 1.2), fresh process each:"
          " time (ns per cell) / peak RSS (bytes per cell)", flush=True)
    for n in SCALING:
        parts = []
        for method in ("larac", "sweep", "heap", "scipy"):
            if (method == "scipy" and n > SCIPY_UP_TO) or (method == "heap" and n > HEAP_UP_TO):
                parts.append(f"{method} -")
                continue
            out = subprocess.run([sys.executable, "-m", "benchmarks.bench_planner", "scale",
                                  str(n), method], capture_output=True, text=True, check=True,
                                 cwd=REPO, env=dict(os.environ))
            r = json.loads(out.stdout.strip().splitlines()[-1])
            cells = n * n
            parts.append(f"{method} {r['s'] * 1e3:.0f} ms ({r['s'] * 1e9 / cells:.0f} ns,"
                         f" {r['peak_mb'] * 2**20 / cells:.0f} B, {r['peak_mb']:.0f} MB)")
        print(f"  {n:>5}^2: " + "; ".join(parts), flush=True)


def _along(a: Cell, b: Cell, frac: float) -> list[Cell]:
    """The cells of a straight line from a toward b, up to frac of the way."""
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
    k = int(round(frac * n))
    return [(round(a[0] + (b[0] - a[0]) * i / n), round(a[1] + (b[1] - a[1]) * i / n))
            for i in range(k + 1)]


def bench_trees() -> None:
    """Directed against plain goal trees on `large` at w = 0.5, the fleet's straight tracks
    sensed up to a point of the crossing, the tree asked for one UAV (or two)."""
    sc = load_scenario("large")
    w = 0.5
    psi = uniform_psi(sc.grid, sc.threat)
    step = (1.0 - w) * psi
    truth = np.zeros((sc.grid.ny, sc.grid.nx), dtype=bool)
    for x, y in sc.threat.agents:
        truth[y, x] = True
    uavs = sc.fleet.uavs
    goal = uavs[0].goal
    cpu_sum = {True: 0.0, False: 0.0}
    cells_sum = {True: 0, False: 0}
    for frac in (0.1, 0.3, 0.5, 0.7, 0.9):
        belief = Belief.from_scenario(sc)
        heads = []
        for u in uavs:
            track = _along(u.start, u.goal, frac)
            for c in track:
                belief.observe(sense_block(c, truth))
            heads.append(track[-1])
        danger = belief.danger()
        for starts in ([heads[4]], [heads[1], heads[7]]):
            row = {}
            for directed in (True, False):
                stats = TreeStats()

                def one(directed: bool = directed, starts: list[Cell] = starts,
                        stats: TreeStats = stats, danger: np.ndarray = danger) -> None:
                    tree_walks(danger, w, step, goal, starts, stats=stats, directed=directed)

                cpu = _cpu_timed(one, 3)
                row[directed] = (cpu, stats.settled)
                cpu_sum[directed] += cpu
                cells_sum[directed] += stats.settled
            (dc, ds), (pc, ps) = row[True], row[False]
            print(f"trees at {frac:.0%} of the crossing, {len(starts)} start(s): directed"
                  f" {ds:>7} cells {dc * 1e3:6.1f} ms, plain {ps:>7} cells {pc * 1e3:6.1f} ms"
                  f" (cells {ds / ps:.2f}x, CPU time {dc / pc:.2f}x)", flush=True)
    print(f"trees, all cases: cells {cells_sum[True] / cells_sum[False]:.2f}x, CPU time"
          f" {cpu_sum[True] / cpu_sum[False]:.2f}x of the plain order (same run, same paths)",
          flush=True)


def run() -> None:
    warm_up()
    bench_quality()
    bench_single()
    bench_scaling()
    bench_trees()


if __name__ == "__main__":
    if sys.argv[1:2] == ["scale"]:
        print(json.dumps(_scaling_child(int(sys.argv[2]), sys.argv[3])))
    elif sys.argv[1:2] == ["part"]:
        warm_up()
        {"quality": bench_quality, "single": bench_single, "scaling": bench_scaling,
         "trees": bench_trees}[sys.argv[2]]()
