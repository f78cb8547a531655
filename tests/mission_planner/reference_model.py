"""A second, plain implementation of the planning model's metrics, for tests only.

Written from the model's definition (docs/model.md: danger kernel, eq. 2-4, sensing and
event order, the Table 2 columns) with nothing but the standard library: no import from
the package under test, no numpy, one loop per formula. It takes the flown paths as given
and recomputes every figure a run reports from them, so a test can compare the product's
numbers with numbers that share none of its code.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field

Cell = tuple[int, int]
DIAGONAL = 1.4142135623730951  # sqrt(2)


@dataclass
class World:
    """The parts of a scenario the metrics depend on, read from its TOML text."""

    nx: int
    ny: int
    cell_size_m: float
    n_hostile: int
    fs: float
    k_o: float
    k_n1: float
    k_n2: float
    agents: list[Cell]
    strengths: list[float]
    intel_occupied: list[Cell]
    intel_empty: list[Cell]
    uavs: dict[int, tuple[Cell, Cell, float]] = field(default_factory=dict)  # start goal speed


def world_from_toml(text: str) -> World:
    doc = tomllib.loads(text)
    g, t = doc["grid"], doc["threat"]
    intel = doc.get("intel", {})
    fleet = doc["fleet"]
    fs = float(t.get("firing_strength", 0.5))
    agents = [(a[0], a[1]) for a in t.get("agents", [])]
    strengths = [float(a[2]) if len(a) > 2 else fs for a in t.get("agents", [])]
    w = World(nx=g["nx"], ny=g["ny"], cell_size_m=float(g["cell_size_m"]),
              n_hostile=t["n_hostile"], fs=fs, k_o=float(t.get("k_o", 1.0)),
              k_n1=float(t.get("k_n1", 0.5)), k_n2=float(t.get("k_n2", 0.25)),
              agents=agents, strengths=strengths,
              intel_occupied=[tuple(c) for c in intel.get("occupied", [])],  # type: ignore[misc]
              intel_empty=[tuple(c) for c in intel.get("empty", [])])  # type: ignore[misc]
    for u in fleet["uav"]:
        w.uavs[u["id"]] = (tuple(u["start"]), tuple(u["goal"]),  # type: ignore[assignment]
                           float(u.get("speed_mps", fleet["speed_mps"])))
    return w


def kernel(w: World, dx: int, dy: int) -> float:
    """k(i - j): ring O, N1 (edge neighbours), N2 (diagonals and two away on an axis)."""
    ax, ay = abs(dx), abs(dy)
    if (ax, ay) == (0, 0):
        return w.k_o
    if ax + ay == 1:
        return w.k_n1
    if (ax, ay) in ((1, 1), (2, 0), (0, 2)):
        return w.k_n2
    return 0.0


def danger_at(w: World, strength: dict[Cell, float], cell: Cell) -> float:
    """P_s(i) = 1 - prod_j (1 - a_j k(i - j)) over every grid cell j."""
    survive = 1.0
    for jy in range(w.ny):
        for jx in range(w.nx):
            survive *= 1.0 - strength.get((jx, jy), 0.0) * kernel(w, cell[0] - jx, cell[1] - jy)
    return 1.0 - survive


class Knowledge:
    """Cells observed occupied / empty; the prior of eq. 4 for the rest."""

    def __init__(self, w: World) -> None:
        self.w = w
        self.seen: dict[Cell, bool] = {}
        for c in w.intel_empty:
            self.learn(c, False)
        for c in w.intel_occupied:
            self.learn(c, True)

    def learn(self, cell: Cell, occupied: bool) -> None:
        if self.seen.get(cell) is True:
            return  # an occupied report is never undone
        self.seen[cell] = occupied

    def q(self) -> float:
        unknown = self.w.nx * self.w.ny - len(self.seen)
        if unknown == 0:
            return 0.0
        found = sum(1 for occ in self.seen.values() if occ)
        return min(max((self.w.n_hostile - found) / unknown, 0.0), 1.0)

    def danger(self, cell: Cell) -> float:
        q = self.q()
        a = {}
        for jy in range(self.w.ny):
            for jx in range(self.w.nx):
                s = self.seen.get((jx, jy))
                p_o = q if s is None else (1.0 if s else 0.0)
                a[(jx, jy)] = p_o * self.w.fs
        return danger_at(self.w, a, cell)


def truth_danger(w: World, cell: Cell) -> float:
    return danger_at(w, dict(zip(w.agents, w.strengths, strict=True)), cell)


def sense(w: World, knowledge: Knowledge, centre: Cell) -> None:
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            x, y = centre[0] + dx, centre[1] + dy
            if 0 <= x < w.nx and 0 <= y < w.ny:
                knowledge.learn((x, y), (x, y) in w.agents)


def step(a: Cell, b: Cell) -> float:
    return DIAGONAL if a[0] != b[0] and a[1] != b[1] else 1.0


def octile(a: Cell, b: Cell) -> float:
    dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dx, dy) + (DIAGONAL - 1.0) * min(dx, dy)


@dataclass
class Row:
    """One UAV's Table 2 row."""

    prior_danger_sum: float
    posterior_danger_sum: float
    distance_cells: float
    distance_m: float
    time_ratio: float
    safety_final: float
    safety_truth: float


def table2(w: World, paths: dict[int, list[Cell]]) -> dict[int, Row]:
    """Every UAV's row from the flown paths, replaying sensing in event order.

    Take-off: each UAV senses its start block at t = 0 (in UAV id order). Then each UAV
    reaches its next centre step * cell / speed seconds after the previous one; events at
    one instant go in increasing UAV id; on entry the prior is read before sensing.
    """
    knowledge = Knowledge(w)
    for uid in sorted(paths):
        sense(w, knowledge, paths[uid][0])
    events: list[tuple[float, int, Cell]] = []
    for uid, path in paths.items():
        t = 0.0
        speed = w.uavs[uid][2]
        for a, b in zip(path, path[1:], strict=False):
            t += step(a, b) * w.cell_size_m / speed
            events.append((t, uid, b))
    events.sort(key=lambda e: (round(e[0], 6), e[1]))
    prior = dict.fromkeys(paths, 0.0)
    for _, uid, cell in events:
        prior[uid] += knowledge.danger(cell)
        sense(w, knowledge, cell)
    rows = {}
    for uid, path in paths.items():
        entered = path[1:]
        final = [knowledge.danger(c) for c in entered]
        truth = [truth_danger(w, c) for c in entered]
        dist = sum(step(a, b) for a, b in zip(path, path[1:], strict=False))
        start, goal, _ = w.uavs[uid]
        rows[uid] = Row(prior_danger_sum=prior[uid], posterior_danger_sum=sum(final),
                        distance_cells=dist, distance_m=dist * w.cell_size_m,
                        time_ratio=dist / octile(start, goal),
                        safety_final=math.prod(1.0 - p for p in final),
                        safety_truth=math.prod(1.0 - p for p in truth))
    return rows


def simple_paths(a: Cell, b: Cell, nx: int, ny: int) -> list[list[Cell]]:
    """Every simple 8-connected path from a to b on an nx x ny grid (brute force, for the
    search tests on tiny grids)."""
    out: list[list[Cell]] = []
    path = [a]
    seen = {a}

    def walk(c: Cell) -> None:
        if c == b:
            out.append(list(path))
            return
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                n = (c[0] + dx, c[1] + dy)
                if (dx or dy) and 0 <= n[0] < nx and 0 <= n[1] < ny and n not in seen:
                    seen.add(n)
                    path.append(n)
                    walk(n)
                    path.pop()
                    seen.remove(n)

    walk(a)
    return out
