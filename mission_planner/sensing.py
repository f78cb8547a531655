"""The downward 3 x 3 sensor of a UAV, driven by a stream of positions (docs/model.md).

One model for every sensor source that reads the scenario's truth: mavplan's SITL vehicles
feed it their physics state, the daemon's emulated sensor feeds it the positions a real
vehicle reports. A UAV senses the 3 x 3 block around a cell when it passes within a quarter
of a cell of that cell's centre; the reading is time-stamped at the closest approach to the
centre (for a UAV flying through centres, exactly when it is there) and comes from the
scenario's truth, with optional seeded false-positive / false-negative rates
(scenario.sensor). The noise generator is seeded from (seed, system id), so the same samples
give the same readings whichever program feeds them.

Pure computation: no sockets, no threads, no clocks. Times are whatever the caller's samples
carry (simulated or boot-time seconds).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mission_planner.habitat import sense_block, truth_occupancy
from mission_planner.scenario import Cell, Scenario

__all__ = [
    "QUARTER",
    "BlockSensor",
    "CellSensor",
    "CellTracker",
    "ObservedCell",
    "Reading",
    "SenseEvent",
    "grid_velocity",
    "noise_rng",
]

ObservedCell = tuple[Cell, bool]
QUARTER = 0.25
AT_CENTRE_M = 0.05  # within 5 cm of a centre is "over it": waypoints are degE7-rounded (~1 cm)
MAX_SHIFT_S = 0.1


@dataclass(frozen=True)
class SenseEvent:
    """A pass over a cell centre: the cell and the time of closest approach."""

    cell: Cell
    time_s: float


@dataclass(frozen=True)
class Reading:
    """One sensor report: the cell passed over, when, and the 3 x 3 block as read."""

    cell: Cell
    time_s: float
    cells: tuple[ObservedCell, ...]


class CellTracker:
    """Detects passes within a quarter cell of cell centres, at their closest approach.

    `max_shift_s` bounds how far the closest-approach time may be moved from the nearest
    sample: the sample spacing (one physics step for the SITL, the telemetry interval for a
    real vehicle's position stream) is the natural bound.
    """

    def __init__(self, nx: int, ny: int, radius: float = QUARTER,
                 at_centre: float = 1e-6, max_shift_s: float = MAX_SHIFT_S) -> None:
        self.nx, self.ny = nx, ny
        self.radius = radius
        self.at_centre = at_centre  # closer than this (cells) counts as over the centre
        self.max_shift_s = max_shift_s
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
        """Feed one sample.

        Parameters
        ----------
        u, v : float
            Position in grid coordinates (cell units; cell (i, j) spans [i, i+1) x [j, j+1)).
        t : float
            Time of the sample, seconds.
        vu, vv : float
            Velocity in cells/s: the reading is time-stamped at the exact closest approach
            of a straight constant-velocity pass, not just at the nearest sample. Zero means
            hovering (a candidate pass fires at once).

        Returns
        -------
        list of SenseEvent
            The passes completed by this sample (usually none, at most two).
        """
        out: list[SenseEvent] = []
        cx, cy = math.floor(u), math.floor(v)
        cell = (cx, cy)
        du, dv = cx + 0.5 - u, cy + 0.5 - v
        d = math.hypot(du, dv)
        v2 = vu * vu + vv * vv
        if v2 > 1e-12:
            m = self.max_shift_s
            t = t + max(-m, min(m, (du * vu + dv * vv) / v2))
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
        """The pending pass, if any (the samples stopped: no closer approach will come)."""
        out: list[SenseEvent] = []
        if self._cand is not None:
            self._fire(out)
        return out


def noise_rng(seed: int, sysid: int) -> random.Random:
    """The sensor-noise generator of the vehicle with MAVLink system id `sysid`."""
    return random.Random(f"sitl-noise:{seed}:{sysid}")


class BlockSensor:
    """The truth-based 3 x 3 reading, with the scenario's seeded noise rates."""

    def __init__(self, scenario: Scenario, rng: random.Random) -> None:
        self.truth: npt.NDArray[np.bool_] = truth_occupancy(scenario.grid, scenario.threat)
        self.fp = scenario.sensor.false_positive
        self.fn = scenario.sensor.false_negative
        self._noise = rng

    def read(self, cell: Cell) -> list[ObservedCell]:
        """The block around `cell` as sensed (cells off the grid are skipped).

        Without noise rates this is the truth; with them, one draw per cell of the block
        in row-major order, so the draws depend only on the sequence of cells read.
        """
        block = sense_block(cell, self.truth)
        if self.fp <= 0.0 and self.fn <= 0.0:
            return block
        out: list[ObservedCell] = []
        for c, occ in block:
            r = self._noise.random()
            out.append((c, (r >= self.fn) if occ else (r < self.fp)))
        return out


class CellSensor:
    """Positions in, sensor reports out: the whole sensor of one UAV.

    Feed `sample()` while the UAV flies its mission, `stop()` once it no longer does
    (landed, disarmed, paused by the caller's rules), and `goal()` when it reaches its goal
    waypoint (its acceptance radius may be wider than a quarter cell: the goal is sensed
    then at the latest, as a UAV senses at its goal).
    """

    def __init__(self, scenario: Scenario, sysid: int, seed: int,
                 max_shift_s: float = MAX_SHIFT_S) -> None:
        grid = scenario.grid
        self.grid = grid
        self.block = BlockSensor(scenario, noise_rng(seed, sysid))
        self.tracker = CellTracker(grid.nx, grid.ny, at_centre=AT_CENTRE_M / grid.cell_size_m,
                                   max_shift_s=max_shift_s)

    @property
    def last(self) -> Cell | None:
        """The last cell reported (None before the first report)."""
        return self.tracker.last

    def sample(self, t: float, u: float, v: float, vu: float = 0.0,
               vv: float = 0.0) -> list[Reading]:
        """One position sample while flying (grid cell units and cells/s; see
        CellTracker.update). Returns the reports it completes."""
        return self._read(self.tracker.update(u, v, t, vu, vv))

    def stop(self) -> list[Reading]:
        """The samples stopped (not flying the mission): the pending pass, if any."""
        return self._read(self.tracker.flush())

    def goal(self, cell: Cell, t: float) -> list[Reading]:
        """The goal waypoint in `cell` was reached at `t`: the pending pass, then the goal
        cell itself unless it was the last one reported."""
        out = self.stop()
        if self.tracker.last != cell and self.grid.contains(cell):
            self.tracker.last = cell
            out.append(self._reading(SenseEvent(cell, t)))
        return out

    def _read(self, events: list[SenseEvent]) -> list[Reading]:
        return [self._reading(ev) for ev in events]

    def _reading(self, ev: SenseEvent) -> Reading:
        return Reading(ev.cell, ev.time_s, tuple(self.block.read(ev.cell)))


def grid_velocity(v_north: float, v_east: float, heading_deg: float,
                  cell_size_m: float) -> tuple[float, float]:
    """A NED ground velocity (m/s, e.g. GLOBAL_POSITION_INT vx / vy over 100) as grid
    velocity in cells/s, for a grid whose +v axis points `heading_deg` clockwise from north.

    Parameters
    ----------
    v_north, v_east : float
        Velocity north and east, m/s.
    heading_deg : float
        The grid's heading (scenario.grid.heading_deg).
    cell_size_m : float
        Cell edge length, metres.

    Returns
    -------
    (vu, vv) : tuple of float
        Velocity along the grid's u and v axes, cells/s.
    """
    h = math.radians(heading_deg)
    c, s = math.cos(h), math.sin(h)
    return (v_east * c - v_north * s) / cell_size_m, (v_north * c + v_east * s) / cell_size_m
