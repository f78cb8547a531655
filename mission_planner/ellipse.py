"""The budget ellipse: the only cells a path within a length budget can visit (docs/model.md).

A path from s to g through c is at least octile(s, c) + octile(c, g) long (no cell is
forbidden, so the 8-connected shortest path between two cells has the octile length).
With a budget B, cells where that sum exceeds B cannot be on a path that fits, so the
bound mode searches only the others: a window of the grid and a mask in it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
import numpy.typing as npt

from mission_planner.scenario import Cell
from mission_planner.search import SQRT2, Region, octile

__all__ = ["REGION_MARGIN", "budget_region"]

# cells within this much (cell units) beyond the budget are kept: room for the rounding of
# octile sums and path lengths, never a cell a fitting path could use
REGION_MARGIN = 1e-6


@numba.njit(cache=True, nogil=True)
def _mark_ellipse(allowed: npt.NDArray[np.bool_], ox: int, oy: int, box: tuple[int, int, int, int],
                  s: tuple[int, int], g: tuple[int, int],
                  limit: float) -> None:  # pragma: no cover - jit
    """allowed[y - oy, x - ox] |= octile(s, c) + octile(c, g) <= limit over the box, in
    `octile`'s operations (the same numbers as the numpy expression, to the bit)."""
    r2 = SQRT2 - 1.0
    x0, y0, x1, y1 = box
    for y in range(y0, y1 + 1):
        dys = abs(y - s[1])
        dyg = abs(y - g[1])
        for x in range(x0, x1 + 1):
            dxs = abs(x - s[0])
            dxg = abs(x - g[0])
            a = r2 * min(dxs, dys) + max(dxs, dys)
            b = r2 * min(dxg, dyg) + max(dxg, dyg)
            if a + b <= limit:
                allowed[y - oy, x - ox] = True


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
        _mark_ellipse(allowed, wx0, wy0, (x0, y0, x1, y1), (int(s[0]), int(s[1])),
                      (int(goal[0]), int(goal[1])), float(b) + REGION_MARGIN)
    return Region(wx0, wy0, allowed)
