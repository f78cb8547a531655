"""Search speed: one fleet replan against a scipy baseline, A*, memory, JIT.

One replan = the danger map from the belief (eq. 3) + the w sweep (11 weights,
docs/model.md#w-sweep) for 10 UAVs sharing a goal. Ours: `sweep.Planner.choose` (one goal tree per
w).
Baseline: the same sweep with `scipy.sparse.csgraph.dijkstra` on a prebuilt CSR graph of
the reversed edges: per w the edge weights are recomputed into the prebuilt structure and
one Dijkstra from the goal is run; paths are read from its predecessors and the same
selection is applied. The belief is the bundled `large` scenario's (1024 x 1024) for the
1024 grid and a synthetic one with the same agent density at 64 and 256; in both, every
UAV has flown the first `FLOWN` of its straight line and sensed the 3 x 3 blocks along it,
and scattered blocks (`SCATTERED`) are known too.

Times are the best of several runs (the machine is shared). Peak RSS (VmHWM; `python -m
benchmarks.bench_search rss 1024`) and JIT start-up (with the on-disk numba cache, and with
an empty NUMBA_CACHE_DIR) are measured in fresh subprocesses. Run: `python -m benchmarks
search` (about 45 s).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mission_planner.habitat import Belief, danger_map, path_danger, sense_block, uniform_psi
from mission_planner.scenario import Cell, Grid, Scenario, Threat, load_scenario
from mission_planner.search import SQRT2, astar, node_costs, octile, warm_up
from mission_planner.sweep import PathPlan, Planner, PlanRequest, select, sweep_weights

SIZES = (64, 256, 1024)
REPEATS = {64: 10, 256: 5, 1024: 3}
BASELINE_REPEATS = {64: 5, 256: 3, 1024: 2}
FLOWN = 0.3  # fraction of each UAV's straight line already flown (and sensed)
SCATTERED = 0.01  # 3 x 3 blocks sensed elsewhere, as a fraction of the cell count
BOUND = 1.2
W_STEP = 0.1
REPO = Path(__file__).resolve().parents[1]


@dataclass
class Case:
    """A replan situation: belief, the UAVs' current cells and budgets, and psi."""

    name: str
    belief: Belief
    requests: list[PlanRequest]
    psi: float


def _synthetic(n: int, seed: int = 7) -> tuple[Grid, Threat, list[Cell], Cell]:
    """Agents at the `large` density (random, plus a row across the middle), 10 UAVs west."""
    rng = np.random.default_rng(seed)
    density = 2400 / 1024 ** 2
    k = max(3, int(round(density * n * n)))
    cells = {(int(x), int(y)) for x, y in rng.integers(0, n, (k, 2))}
    row = n // 2 + n // 8
    cells |= {(x, row) for x in range(n // 3, n // 3 + max(3, n // 8))}
    agents = tuple(sorted(cells))
    grid = Grid(n, n, 10.0, 47.397742, 8.545594)
    threat = Threat(len(agents), agents=agents, agent_strengths=(0.5,) * len(agents))
    starts = [(0, int((i + 0.5) * n / 10)) for i in range(10)]
    return grid, threat, starts, (n - 4, n // 2)


def _line(a: Cell, b: Cell, frac: float) -> list[Cell]:
    steps = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
    m = int(steps * frac)
    return [(round(a[0] + (b[0] - a[0]) * i / steps), round(a[1] + (b[1] - a[1]) * i / steps))
            for i in range(m + 1)]


def make_case(n: int) -> Case:
    if n == 1024 and (REPO / "mission_planner" / "scenarios" / "large.toml").exists():
        sc: Scenario = load_scenario("large")
        grid, threat = sc.grid, sc.threat
        starts = [u.start for u in sc.fleet.uavs]
        goals = [u.goal for u in sc.fleet.uavs]
        name = "large scenario"
    else:
        grid, threat, starts, goal = _synthetic(n)
        goals = [goal] * len(starts)
        name = "synthetic"
    truth = np.zeros((grid.ny, grid.nx), dtype=bool)
    for x, y in threat.agents:
        truth[y, x] = True
    belief = Belief(grid, threat)
    rng = np.random.default_rng(11)  # scattered blocks sensed by other means (intel, broadcasts)
    for x, y in rng.integers(0, grid.nx, (int(SCATTERED * grid.n_cells), 2)):
        belief.observe(sense_block((int(x), int(y)), truth))
    requests = []
    for s, g in zip(starts, goals, strict=True):
        flown_cells = _line(s, g, FLOWN)
        for c in flown_cells:
            belief.observe(sense_block(c, truth))
        flown = sum(octile(a, b) for a, b in zip(flown_cells, flown_cells[1:], strict=False))
        requests.append(PlanRequest(flown_cells[-1], g, BOUND * octile(s, g) - flown))
    return Case(f"{name} {grid.nx}x{grid.ny}", belief, requests, uniform_psi(grid, threat))


def fresh_danger(belief: Belief) -> np.ndarray:
    """Eq. 3 recomputed (not the belief's cache): part of every replan."""
    return danger_map(belief.occupancy() * belief.threat.firing_strength, belief.kernel)


def replan_ours(case: Case, search: str = "sweep", workers: int | None = None) -> list[PathPlan]:
    danger = fresh_danger(case.belief)
    planner = Planner(case.psi, workers=workers)
    return [c.chosen for c in planner.choose(danger, case.requests, w_step=W_STEP,
                                             search=search)]


class ScipySweep:
    """The baseline: a CSR graph of the reversed 8-connected edges, built once per grid."""

    def __init__(self, ny: int, nx: int) -> None:
        from scipy.sparse import csr_matrix

        idx = np.arange(nx * ny).reshape(ny, nx)
        rows, cols, dds = [], [], []
        for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1)):
            # original edge m -> n (n = m + d) costs step * |d| + ncost[n]; reversed: n -> m
            src = idx[max(0, -dy):ny - max(0, dy), max(0, -dx):nx - max(0, dx)]  # m
            dst = idx[max(0, dy):ny - max(0, -dy), max(0, dx):nx - max(0, -dx)]  # n
            rows.append(dst.ravel())
            cols.append(src.ravel())
            dds.append(np.full(src.size, SQRT2 if dx and dy else 1.0))
        r, c, d = np.concatenate(rows), np.concatenate(cols), np.concatenate(dds)
        order = np.lexsort((c, r))
        self.row, self.dd = r[order].astype(np.int32), d[order]
        self.graph = csr_matrix((np.ones(len(order)), (self.row, c[order])),
                                shape=(nx * ny, nx * ny))
        self.graph.sort_indices()
        self.nx = nx

    def refresh(self, ncost: np.ndarray, step: float) -> None:
        np.multiply(self.dd, step, out=self.graph.data)
        self.graph.data += ncost.ravel()[self.row]

    def paths_at(self, danger: np.ndarray, w: float, psi: float,
                 requests: list[PlanRequest]) -> list[PathPlan]:
        from scipy.sparse.csgraph import dijkstra

        self.refresh(node_costs(danger, w), (1.0 - w) * psi)
        goal = requests[0].goal
        g = goal[1] * self.nx + goal[0]
        dist, pred = dijkstra(self.graph, directed=True, indices=g, return_predecessors=True)
        out = []
        for r in requests:
            node = r.start[1] * self.nx + r.start[0]
            path = [r.start]
            length = 0.0
            while node != g:
                nxt = int(pred[node])
                cell = (nxt % self.nx, nxt // self.nx)
                diagonal = cell[0] != path[-1][0] and cell[1] != path[-1][1]
                length += SQRT2 if diagonal else 1.0
                node = nxt
                path.append(cell)
            dsum, safety = path_danger(danger, path)
            out.append(PathPlan(w, path, length, dsum, float(dist[r.start[1] * self.nx
                                                                 + r.start[0]]), safety))
        return out


def replan_scipy(case: Case, base: ScipySweep) -> list[PathPlan]:
    danger = fresh_danger(case.belief)
    per_w = [base.paths_at(danger, w, case.psi, case.requests) for w in sweep_weights(W_STEP)]
    return [select([p[j] for p in per_w], r.budget, "risk").chosen
            for j, r in enumerate(case.requests)]


def _timed(fn, repeats: int) -> float:
    """Best wall time of `repeats` runs: the machine is shared, the minimum is the code's."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_replans() -> None:
    """Fleet replan: the sweep (ellipse, threads) and LARAC against the scipy sweep."""
    for n in SIZES:
        case = make_case(n)
        base = ScipySweep(n, n)
        theirs = _timed(lambda: replan_scipy(case, base), BASELINE_REPEATS[n])  # noqa: B023
        b = replan_scipy(case, base)
        for search in ("sweep", "larac"):
            ours = _timed(lambda: replan_ours(case, search), REPEATS[n])  # noqa: B023
            a = replan_ours(case, search)
            diff = [x.danger_sum - y.danger_sum for x, y in zip(a, b, strict=True)]
            print(f"replan {case.name:>24} {search:>5}: ours {ours * 1e3:8.1f} ms   scipy sweep"
                  f" {theirs * 1e3:8.1f} ms   ratio {theirs / ours:5.1f}x   (10 UAVs, bound"
                  f" {BOUND}; chosen danger minus scipy's: min {min(diff):.3g},"
                  f" max {max(diff):.3g})", flush=True)


def bench_astar() -> None:
    for n in (256, 1024):
        case = make_case(n)
        danger = fresh_danger(case.belief)
        r = case.requests[len(case.requests) // 2]
        for w in (0.0, 0.5, 1.0):
            ncost = node_costs(danger, w)
            step = (1.0 - w) * case.psi
            t = _timed(lambda: astar(ncost, step, r.start, r.goal), 3)  # noqa: B023
            res = astar(ncost, step, r.start, r.goal)
            print(f"A* {n}x{n} w={w:.1f} {r.start}->{r.goal}: {t * 1e3:7.1f} ms,"
                  f" {res.expanded} nodes expanded of {n * n} (length {res.length:.1f})",
                  flush=True)


def _child(args: list[str], env: dict[str, str] | None = None) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-m", "benchmarks.bench_search", *args],
                         capture_output=True, text=True, check=True, cwd=REPO,
                         env={**os.environ, **(env or {})})
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_memory() -> None:
    r = _child(["rss", "1024"])
    print(f"peak RSS of a 1024x1024 replan (fresh process, VmHWM): {r['peak_mb']:.0f} MB"
          f" (before the replan, with imports, warm-up and belief: {r['base_mb']:.0f} MB;"
          f" target < 300 MB)", flush=True)


_JIT_PROBE = """
import json, time
t0 = time.perf_counter()
import mission_planner.search as search
t1 = time.perf_counter()
search.warm_up()
print(json.dumps({"import_s": t1 - t0, "warm_s": time.perf_counter() - t1}))
"""


def bench_jit() -> None:
    def probe(env: dict[str, str]) -> dict[str, float]:
        out = subprocess.run([sys.executable, "-c", _JIT_PROBE], capture_output=True, text=True,
                             check=True, cwd=REPO, env={**os.environ, **env})
        return json.loads(out.stdout.strip().splitlines()[-1])

    warm = probe({})
    with tempfile.TemporaryDirectory() as tmp:
        cold = probe({"NUMBA_CACHE_DIR": tmp})
    print(f"JIT start-up, fresh process: import {warm['import_s']:.2f} s + warm-up"
          f" {warm['warm_s']:.2f} s with the on-disk cache; warm-up {cold['warm_s']:.1f} s"
          f" compiling without it (paid once per machine: numba cache=True)", flush=True)


def run() -> None:
    warm_up()
    bench_jit()
    bench_replans()
    bench_astar()
    bench_memory()


def peak_rss_mb() -> float:
    """This process's peak RSS: VmHWM (ru_maxrss would include the parent's, from the fork)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _main(argv: list[str]) -> None:
    if argv[0] == "rss":
        n = int(argv[1])
        warm_up()
        case = make_case(n)
        base = peak_rss_mb()
        replan_ours(case)
        print(json.dumps({"peak_mb": peak_rss_mb(), "base_mb": base}))


if __name__ == "__main__":
    _main(sys.argv[1:])
