"""Sensor and threat models of a flown vehicle (MODEL.md section 7).

A vehicle senses the 3 x 3 block around a cell when it passes within a quarter of a cell
of that cell's centre. The reading is time-stamped at the closest approach to the centre
(for the `ideal` model, which flies through centres, exactly when it is there), so that a
SITL run reproduces the in-process simulation's event times. Readings come from the
scenario's truth, with optional seeded false-positive / false-negative rates
(scenario.sensor). In lethal mode, entering a cell (every sensed cell but the start one)
shoots the vehicle down with probability P_s of that cell from the TRUE agents (eq. 2).
Each vehicle has its own generators seeded from (seed, system id), one for noise and one
for lethality, so that enabling one does not change the other's draws.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mission_planner.habitat import sense_block, truth_danger, truth_occupancy
from mission_planner.scenario import Cell, Scenario

ObservedCell = tuple[Cell, bool]
QUARTER = 0.25


@dataclass(frozen=True)
class SenseEvent:
    cell: Cell
    time_s: float


class CellTracker:
    """Detects passes within a quarter cell of cell centres, at their closest approach."""

    def __init__(self, nx: int, ny: int, radius: float = QUARTER,
                 at_centre: float = 1e-6) -> None:
        self.nx, self.ny = nx, ny
        self.radius = radius
        self.at_centre = at_centre  # closer than this (cells) counts as over the centre
        self.last: Cell | None = None
        self._cand: tuple[Cell, float, float] | None = None  # cell, distance, time

    def _fire(self, out: list[SenseEvent]) -> None:
        assert self._cand is not None
        cell, _, t = self._cand
        self._cand = None
        self.last = cell
        out.append(SenseEvent(cell, t))

    def update(self, u: float, v: float, t: float, vu: float = 0.0,
               vv: float = 0.0) -> list[SenseEvent]:
        """Feed the position (grid coordinates, cell units) at time t, and the velocity
        (cells/s): the reading is time-stamped at the exact closest approach of a straight
        constant-velocity pass, not just at the nearest sample."""
        out: list[SenseEvent] = []
        cx, cy = math.floor(u), math.floor(v)
        cell = (cx, cy)
        du, dv = cx + 0.5 - u, cy + 0.5 - v
        d = math.hypot(du, dv)
        v2 = vu * vu + vv * vv
        if v2 > 1e-12:
            # bounded: the nearest sample is within one physics step of the true pass
            t = t + max(-0.1, min(0.1, (du * vu + dv * vv) / v2))
        near = d < self.radius and 0 <= cx < self.nx and 0 <= cy < self.ny
        cand = self._cand
        if cand is not None:
            if cand[0] != cell or not near:
                self._fire(out)
            elif d > cand[1]:
                self._fire(out)  # moving away again: the closest approach has passed
                return out
            else:
                self._cand = (cell, d, t)
        if near and cell != self.last and self._cand is None:
            self._cand = (cell, d, t)
        if self._cand is not None and (self._cand[1] < self.at_centre or v2 <= 1e-12):
            self._fire(out)  # at the centre, or hovering: no closer approach is coming
        return out

    def flush(self) -> list[SenseEvent]:
        out: list[SenseEvent] = []
        if self._cand is not None:
            self._fire(out)
        return out


class SensorModel:
    """The truth-based 3 x 3 sensor and the lethal-mode shooter of one vehicle."""

    def __init__(self, scenario: Scenario, sysid: int, seed: int, lethal: bool = False) -> None:
        self.truth: npt.NDArray[np.bool_] = truth_occupancy(scenario.grid, scenario.threat)
        self.fp = scenario.sensor.false_positive
        self.fn = scenario.sensor.false_negative
        self.lethal = lethal
        self.danger = truth_danger(scenario) if lethal else None
        self._noise = random.Random(f"sitl-noise:{seed}:{sysid}")
        self._shots = random.Random(f"sitl-lethal:{seed}:{sysid}")

    def read(self, cell: Cell) -> list[ObservedCell]:
        block = sense_block(cell, self.truth)
        if self.fp <= 0.0 and self.fn <= 0.0:
            return block
        out: list[ObservedCell] = []
        for c, occ in block:
            r = self._noise.random()
            out.append((c, (r >= self.fn) if occ else (r < self.fp)))
        return out

    def shot_down(self, cell: Cell) -> bool:
        if self.danger is None:
            return False
        p = float(self.danger[cell[1], cell[0]])
        return self._shots.random() < p
