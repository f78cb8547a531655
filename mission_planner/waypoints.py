"""Grid paths to waypoints.

A planned path is a list of neighbouring cells. An autopilot flies straight lines between
waypoints, so only the cells where the step direction changes are needed: a straight run
of cells (same step vector) is one leg, and the straight line between the centres of its
two ends crosses exactly the cells of the run (a diagonal run touches the corners between
its cells, never the inside of another cell). An optional maximum leg length keeps
intermediate cells of a long run; they are cells of the path too, so the flown polyline
still never leaves the planned cells. Start and goal are always kept.

Acceptance radius: r = min(s / 4, 255 m) for cell side s. A waypoint then counts as
reached only while the vehicle is within a quarter cell of the centre, i.e. well inside
the planned cell (whose inscribed circle has radius s / 2), leaving s / 4 for position
error and for the corner the vehicle cuts when it turns early. 255 m is the largest
radius ArduPlane stores (docs/missions.md#ardupilot-as-a-target); PX4 treats 0 as "use
NAV_ACC_RAD", which
this formula never produces since s > 0 (docs/missions.md#mission-items).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mission_planner.geodesy import georef_for
from mission_planner.scenario import Cell, Grid

MAX_ACCEPT_RADIUS_M = 255.0


def acceptance_radius_m(cell_size_m: float) -> float:
    """r = min(s / 4, 255): see the module docstring for why."""
    if not cell_size_m > 0:
        raise ValueError(f"cell size must be positive, got {cell_size_m}")
    return min(cell_size_m / 4.0, MAX_ACCEPT_RADIUS_M)


def _dedupe(path: Sequence[Cell]) -> list[Cell]:
    out: list[Cell] = []
    for c in path:
        cell = (int(c[0]), int(c[1]))
        if not out or out[-1] != cell:
            out.append(cell)
    return out


def reduce_path(path: Sequence[Cell], cell_size_m: float = 1.0,
                max_leg_m: float = 0.0) -> list[Cell]:
    """The cells of `path` to fly to: start, every turn, goal (and leg splits).

    `max_leg_m` > 0 caps the length of a leg, measured on the grid (cell size times the
    centre-to-centre distance in cells); a run longer than that keeps every k-th cell
    with k = max(1, floor(max_leg_m / step length)). Repeated consecutive cells are
    dropped first.
    """
    cells = _dedupe(path)
    if len(cells) <= 1:
        return cells
    turns = [0]
    for i in range(1, len(cells) - 1):
        before = (cells[i][0] - cells[i - 1][0], cells[i][1] - cells[i - 1][1])
        after = (cells[i + 1][0] - cells[i][0], cells[i + 1][1] - cells[i][1])
        if before != after:
            turns.append(i)
    turns.append(len(cells) - 1)
    keep_idx: list[int] = [0]
    for i, j in zip(turns[:-1], turns[1:], strict=True):
        if max_leg_m > 0:
            step = (cells[i + 1][0] - cells[i][0], cells[i + 1][1] - cells[i][1])
            k = max(1, math.floor(max_leg_m / (math.hypot(*step) * cell_size_m) + 1e-9))
            keep_idx.extend(range(i + k, j, k))
        keep_idx.append(j)
    return [cells[i] for i in keep_idx]


def expand_path(cells: Sequence[Cell]) -> list[Cell] | None:
    """The neighbouring cells a reduced path flies: the inverse of `reduce_path`.

    Consecutive kept cells lie on one of the 8 grid directions (every turn is kept), so the
    cells between them are the straight run. Repeated consecutive cells are dropped first.

    Returns
    -------
    The path, start first; None when two consecutive cells share no grid direction (not a
    reduced path).
    """
    kept = _dedupe(cells)
    if not kept:
        return []
    out = [kept[0]]
    for (ax, ay), (bx, by) in zip(kept, kept[1:], strict=False):
        dx, dy = bx - ax, by - ay
        if dx and dy and abs(dx) != abs(dy):
            return None
        n = max(abs(dx), abs(dy))
        sx, sy = (dx > 0) - (dx < 0), (dy > 0) - (dy < 0)
        out.extend((ax + k * sx, ay + k * sy) for k in range(1, n + 1))
    return out


@dataclass(frozen=True)
class Waypoint:
    """One place to fly to: its cell, its WGS84 centre and altitude, its acceptance radius."""

    cell: Cell
    lat: float
    lon: float
    alt_m: float
    accept_radius_m: float


def waypoints_for(grid: Grid, path: Sequence[Cell], altitude_m: float,
                  max_leg_m: float = 0.0) -> list[Waypoint]:
    """Reduce `path` and place each kept cell at its centre (docs/model.md#habitat)."""
    cells = reduce_path(path, grid.cell_size_m, max_leg_m)
    if not cells:
        return []
    lats, lons = georef_for(grid).cell_centers(cells)
    r = acceptance_radius_m(grid.cell_size_m)
    return [Waypoint(cell=c, lat=float(la), lon=float(lo), alt_m=altitude_m, accept_radius_m=r)
            for c, la, lo in zip(cells, lats, lons, strict=True)]


def crossed_cells(a: tuple[float, float], b: tuple[float, float],
                  samples_per_cell: int = 16) -> set[Cell]:
    """Cells whose interior the segment a-b (grid units) enters, by dense sampling.

    Samples that fall on a cell boundary (within 1e-9) are skipped: touching the corner
    shared by diagonal cells is not entering the other two.
    """
    n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) * samples_per_cell))
    out: set[Cell] = set()
    for i in range(n + 1):
        t = i / n
        u = a[0] + (b[0] - a[0]) * t
        v = a[1] + (b[1] - a[1]) * t
        fu, fv = u - math.floor(u), v - math.floor(v)
        if min(fu, 1 - fu) < 1e-9 or min(fv, 1 - fv) < 1e-9:
            continue
        out.add((math.floor(u), math.floor(v)))
    return out
