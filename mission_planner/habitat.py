"""Danger maps and the belief they are computed from (docs/model.md#habitat to
docs/model.md#belief-update).

Everything is an (ny, nx) numpy array indexed [y, x]. The kernel of eq. 1 has 13
non-zero offsets, so a danger map is 13 shifted multiplications of the grid: no Python
loop over cells.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mission_planner.scenario import Cell, Grid, Scenario, Threat

FloatMap = npt.NDArray[np.float64]

UNKNOWN = -1
EMPTY = 0
OCCUPIED = 1

# docs/model.md#danger-kernel: ring membership of each offset (dx, dy) = i - j.
RING_O = ((0, 0),)
RING_N1 = ((1, 0), (-1, 0), (0, 1), (0, -1))
RING_N2 = ((1, 1), (1, -1), (-1, 1), (-1, -1), (2, 0), (-2, 0), (0, 2), (0, -2))


@dataclass(frozen=True)
class Kernel:
    """Weights of the rings O, N1, N2 (docs/model.md#danger-kernel, configurable)."""

    k_o: float = 1.0
    k_n1: float = 0.5
    k_n2: float = 0.25

    @classmethod
    def from_threat(cls, threat: Threat) -> Kernel:
        return cls(threat.k_o, threat.k_n1, threat.k_n2)

    def offsets(self) -> list[tuple[int, int, float]]:
        out = [(dx, dy, self.k_o) for dx, dy in RING_O]
        out += [(dx, dy, self.k_n1) for dx, dy in RING_N1]
        out += [(dx, dy, self.k_n2) for dx, dy in RING_N2]
        return [o for o in out if o[2] > 0.0]


def danger_map(strength: FloatMap, kernel: Kernel) -> FloatMap:
    """P_s(i) = 1 - prod_j (1 - a_j k(i - j)), with a_j = p_O(j) * fs_j (eq. 2 and eq. 3).

    `strength` holds a_j per cell; cells outside the grid hold no agent.
    """
    ny, nx = strength.shape
    survive = np.ones((ny, nx), dtype=np.float64)
    for dx, dy, k in kernel.offsets():
        # agent at j = i - (dx, dy) affects i: survive[i] *= 1 - a[i - d] * k
        ys_dst = slice(max(dy, 0), ny + min(dy, 0))
        xs_dst = slice(max(dx, 0), nx + min(dx, 0))
        ys_src = slice(max(-dy, 0), ny + min(-dy, 0))
        xs_src = slice(max(-dx, 0), nx + min(-dx, 0))
        survive[ys_dst, xs_dst] *= 1.0 - k * strength[ys_src, xs_src]
    return 1.0 - survive


def truth_strength(grid: Grid, threat: Threat) -> FloatMap:
    """a_j of the true agents (per-agent firing strengths)."""
    a = np.zeros((grid.ny, grid.nx), dtype=np.float64)
    for (x, y), fs in zip(threat.agents, threat.agent_strengths, strict=True):
        a[y, x] = fs
    return a


def truth_danger(scenario: Scenario) -> FloatMap:
    """Eq. 2: P_s from the true agents, used by simulators (lethal mode, safety_truth)."""
    return danger_map(truth_strength(scenario.grid, scenario.threat),
                      Kernel.from_threat(scenario.threat))


def truth_occupancy(grid: Grid, threat: Threat) -> npt.NDArray[np.bool_]:
    occ = np.zeros((grid.ny, grid.nx), dtype=bool)
    for x, y in threat.agents:
        occ[y, x] = True
    return occ


def uniform_psi(grid: Grid, threat: Threat) -> float:
    """Default psi: mean P_s under the uniform prior n_HA / n_C (docs/model.md#edge-cost)."""
    q = min(max(threat.n_hostile / grid.n_cells, 0.0), 1.0)
    a = np.full((grid.ny, grid.nx), q * threat.firing_strength)
    return float(danger_map(a, Kernel.from_threat(threat)).mean())


class Belief:
    """What one agent knows: each cell unknown, empty or occupied, and the prior of eq. 4.

    Merging is a join: unknown < empty < occupied. Applying the same observation twice
    changes nothing, and observations applied in any order give the same belief, so
    agents that share their observations converge (with perfect sensors no conflict
    arises; with a noisy sensor an occupied report wins).
    """

    def __init__(self, grid: Grid, threat: Threat) -> None:
        self.grid = grid
        self.threat = threat
        self.kernel = Kernel.from_threat(threat)
        self.state = np.full((grid.ny, grid.nx), UNKNOWN, dtype=np.int8)
        self.n_observed = 0
        self.n_occupied = 0
        self.version = 0
        self._danger: FloatMap | None = None
        # the kernel patterns of the cells near the border or an observation
        # (`danger_kernel.DangerPatterns`), kept up to date from the cells observed since
        self._patterns: Any = None
        self._fresh: list[Cell] = []

    @classmethod
    def from_scenario(cls, scenario: Scenario, with_intel: bool = True) -> Belief:
        b = cls(scenario.grid, scenario.threat)
        if with_intel:
            b.observe([(c, True) for c in scenario.intel.occupied]
                      + [(c, False) for c in scenario.intel.empty])
        return b

    def copy(self) -> Belief:
        b = Belief(self.grid, self.threat)
        b.state = self.state.copy()
        b.n_observed, b.n_occupied, b.version = self.n_observed, self.n_occupied, self.version
        b._danger = self._danger
        return b

    def observe(self, cells: Iterable[tuple[Cell, bool]]) -> list[tuple[Cell, bool]]:
        """Apply observations; returns those that changed the belief (the new information)."""
        new: list[tuple[Cell, bool]] = []
        for (x, y), occupied in cells:
            if not (0 <= x < self.grid.nx and 0 <= y < self.grid.ny):
                continue
            s = int(self.state[y, x])
            target = OCCUPIED if occupied else EMPTY
            if s >= target:
                continue
            if s == UNKNOWN:
                self.n_observed += 1
            if target == OCCUPIED:
                self.n_occupied += 1
            self.state[y, x] = target
            new.append(((x, y), bool(occupied)))
            if self._patterns is not None:
                self._fresh.append((x, y))
        if new:
            self.version += 1
            self._danger = None
        return new

    def known(self, cell: Cell) -> int:
        return int(self.state[cell[1], cell[0]])

    @property
    def prior(self) -> float:
        """Eq. 4: q = (n_HA - n_V) / (n_C - v), clamped to [0, 1]."""
        unknown = self.grid.n_cells - self.n_observed
        if unknown <= 0:
            return 0.0
        q = (self.threat.n_hostile - self.n_occupied) / unknown
        return min(max(q, 0.0), 1.0)

    def occupancy(self) -> FloatMap:
        """p_O per cell: 1 observed occupied, 0 observed empty, q unknown."""
        p = np.full(self.state.shape, self.prior, dtype=np.float64)
        p[self.state == EMPTY] = 0.0
        p[self.state == OCCUPIED] = 1.0
        return p

    def danger(self) -> FloatMap:
        """Eq. 3 with the assumed firing strength; cached until the belief changes.

        Every cell whose kernel reaches only unknown cells inside the grid has the same
        danger (a function of the prior q alone): it is computed once; every other cell's
        danger is that of its kernel pattern (`danger_kernel.DangerPatterns`, updated only
        around the cells observed since the last map), each distinct pattern computed in
        `danger_map`'s order of operations (the same numbers to the bit).
        """
        if self._danger is None:
            off = self.kernel.offsets()
            fs = self.threat.firing_strength
            a_unk = self.prior * fs
            survive = 1.0
            for _, _, k in off:
                survive *= 1.0 - k * a_unk
            from mission_planner.danger_kernel import DangerPatterns

            ks = np.array([o[2] for o in off], dtype=np.float64)
            if self._patterns is None:
                self._patterns = DangerPatterns(
                    self.state, np.array([o[0] for o in off], dtype=np.int64),
                    np.array([o[1] for o in off], dtype=np.int64))
                self._fresh = []
            elif self._fresh:
                arr = np.asarray(self._fresh, dtype=np.int64)
                self._fresh = []
                self._patterns.update(self.state, arr[:, 0], arr[:, 1])
            d = np.full(self.state.shape, 1.0 - survive)
            self._patterns.fill(d, self.prior, fs, ks)
            d.setflags(write=False)
            self._danger = d
        return self._danger

    def adopt_danger(self, other: Belief) -> bool:
        """Take `other`'s danger map as this belief's if both know the same: every cell
        unknown, empty or occupied alike (so the same prior). The map is a function of
        those alone, computed to the same bits whichever way (`danger`), so this saves
        computing it again. Returns whether it was taken (False: other has no map yet, or
        they differ)."""
        d = other._danger
        if (d is None or other.grid != self.grid or other.threat != self.threat
                or (other.n_observed, other.n_occupied) != (self.n_observed, self.n_occupied)
                or not np.array_equal(other.state, self.state)):
            return False
        if self._danger is None:
            self._danger = d
        return True

    def danger_at(self, cell: Cell) -> float:
        """P_s of one cell, equal to `danger()[y, x]` to the bit, without the whole map."""
        x, y = cell
        if self._danger is not None:
            return float(self._danger[y, x])
        fs = self.threat.firing_strength
        a_unk = self.prior * fs
        survive = 1.0
        for dx, dy, k in self.kernel.offsets():
            jx, jy = x - dx, y - dy
            if 0 <= jx < self.grid.nx and 0 <= jy < self.grid.ny:
                st = int(self.state[jy, jx])
                a = a_unk if st == UNKNOWN else (1.0 * fs if st == OCCUPIED else 0.0 * fs)
                survive *= 1.0 - k * a
        return 1.0 - survive

    def observed_cells(self) -> list[tuple[Cell, bool]]:
        ys, xs = np.nonzero(self.state != UNKNOWN)
        return [((int(x), int(y)), bool(self.state[y, x] == OCCUPIED)) for y, x in zip(ys, xs,
                                                                                       strict=True)]


def sense_block(center: Cell, truth: npt.NDArray[np.bool_]) -> list[tuple[Cell, bool]]:
    """The 3 x 3 block under a UAV, read from the truth (cells off the grid are skipped)."""
    ny, nx = truth.shape
    cx, cy = center
    out: list[tuple[Cell, bool]] = []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            x, y = cx + dx, cy + dy
            if 0 <= x < nx and 0 <= y < ny:
                out.append(((x, y), bool(truth[y, x])))
    return out


def path_danger(danger: FloatMap, path: Sequence[Cell]) -> tuple[float, float]:
    """(danger sum R, safety factor S) over the cells entered, start excluded (section 5)."""
    if len(path) < 2:
        return 0.0, 1.0
    arr = np.asarray(path[1:], dtype=np.int64)
    p = danger[arr[:, 1], arr[:, 0]]
    return float(p.sum()), float(np.prod(1.0 - p))
