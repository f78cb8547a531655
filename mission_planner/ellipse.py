"""The budget ellipse: the only cells a path within a length budget can visit (docs/model.md).

A path from s to g through c is at least octile(s, c) + octile(c, g) long (no cell is
forbidden, so the 8-connected shortest path between two cells has the octile length).
With a budget B, cells where that sum exceeds B cannot be on a path that fits, so the
bound mode searches only the others: a window of the grid and a mask in it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mission_planner.scenario import Cell
from mission_planner.search import SQRT2, Region, octile

__all__ = ["REGION_MARGIN", "budget_region"]

# cells within this much (cell units) beyond the budget are kept: room for the rounding of
# octile sums and path lengths, never a cell a fitting path could use
REGION_MARGIN = 1e-6


def _octile_grid(xs: np.ndarray, ys: np.ndarray, c: Cell) -> np.ndarray:
    dx = np.abs(xs[None, :] - c[0])
    dy = np.abs(ys[:, None] - c[1])
    return (SQRT2 - 1.0) * np.minimum(dx, dy) + np.maximum(dx, dy)


def budget_region(shape: tuple[int, int], goal: Cell,
                  trips: Sequence[tuple[Cell, float]]) -> Region | None:
    """The union, over (start, budget) trips to `goal`, of their ellipses.

    Parameters
    ----------
    shape : (ny, nx) of the grid.
    goal : the common goal.
    trips : (start, budget) pairs, budgets in cell units.

    Returns
    -------
    The window and mask, or None when a trip's budget is below its octile distance
    (nothing fits: the shortest path is taken, searched over the whole grid).
    """
    ny, nx = shape
    boxes = []
    for s, b in trips:
        if not b + REGION_MARGIN >= octile(s, goal):
            return None
        r = b + REGION_MARGIN
        x0 = max(0, math.floor((s[0] + goal[0] - r) / 2.0))
        x1 = min(nx - 1, math.ceil((s[0] + goal[0] + r) / 2.0))
        y0 = max(0, math.floor((s[1] + goal[1] - r) / 2.0))
        y1 = min(ny - 1, math.ceil((s[1] + goal[1] + r) / 2.0))
        boxes.append((x0, y0, x1, y1))
    if not boxes:
        return None
    wx0 = min(b[0] for b in boxes)
    wy0 = min(b[1] for b in boxes)
    wx1 = max(b[2] for b in boxes)
    wy1 = max(b[3] for b in boxes)
    allowed = np.zeros((wy1 - wy0 + 1, wx1 - wx0 + 1), dtype=bool)
    for (s, b), (x0, y0, x1, y1) in zip(trips, boxes, strict=True):
        xs = np.arange(x0, x1 + 1)
        ys = np.arange(y0, y1 + 1)
        inside = _octile_grid(xs, ys, s) + _octile_grid(xs, ys, goal) <= b + REGION_MARGIN
        allowed[y0 - wy0:y1 - wy0 + 1, x0 - wx0:x1 - wx0 + 1] |= inside
    return Region(wx0, wy0, allowed)
