"""Where the vehicle is along the plan its agent uploaded: no sockets, no clocks.

The agent learns progress from cell centres reached (sensor reports, lockstep steps) and
from the vehicle's position; this module turns those into what a replan needs: the cell
to plan from (the one the vehicle is flying to, or at), the distance flown at that cell,
the cells kept before it, the first waypoint of a new mission still ahead of the vehicle,
and the cells a vehicle passed without a report (filled in from the plan). See
docs/loop.md, "Where the vehicle is".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from mission_planner.scenario import Cell
from mission_planner.simulate import step_length

GridPos = tuple[float, float]
ON_PLAN_CELLS = 0.75    # a vehicle farther than this from every plan edge is off the plan


@dataclass(frozen=True)
class Origin:
    """Where a replan starts: `cell`, the distance flown when there, and `head`, the cells
    of the current plan kept before it (the vehicle flies them anyway)."""

    cell: Cell
    flown: float
    head: list[Cell] = field(default_factory=list)


def nearest_edge(path: Sequence[Cell], pos: GridPos) -> tuple[int | None, float]:
    """Index j of the edge path[j] -> path[j+1] (between cell centres) nearest to `pos`.

    Parameters
    ----------
    path : cells, neighbours in order
    pos : grid coordinates (cell units, cell (x, y) spans [x, x+1) x [y, y+1))

    Returns
    -------
    (j, distance in cells); (None, inf) for a path of one cell.
    """
    best: tuple[int | None, float] = (None, math.inf)
    px, py = pos
    for j in range(len(path) - 1):
        ax, ay = path[j][0] + 0.5, path[j][1] + 0.5
        dx, dy = path[j + 1][0] + 0.5 - ax, path[j + 1][1] + 0.5 - ay
        t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
        d = math.hypot(px - ax - t * dx, py - ay - t * dy)
        if d < best[1] - 1e-12:
            best = (j, d)
    return best


def _centre_distance(cell: Cell, pos: GridPos) -> float:
    return math.hypot(pos[0] - cell[0] - 0.5, pos[1] - cell[1] - 0.5)


class PlanTracker:
    """The plan ahead of one vehicle: plan[0] is the last cell centre it reached."""

    def __init__(self, start: Cell, grid_size: tuple[int, int]) -> None:
        self.plan: list[Cell] = [start]
        self.flown = 0.0
        self.nx, self.ny = grid_size
        self._passed: set[Cell] = set()

    # ------------------------------------------------------------------ progress

    def advance_to(self, cell: Cell) -> None:
        """The vehicle reached `cell`'s centre: move along the plan, counting the flight."""
        if cell == self.plan[0] or cell in self._passed:
            return
        if cell in self.plan:
            k = self.plan.index(cell)
            for a, b in zip(self.plan[:k], self.plan[1:k + 1], strict=True):
                self.flown += step_length(a, b)
                self._passed.add(a)
            self.plan = self.plan[k:]
        else:  # off plan (e.g. a foreign mission): count the straight step
            self.flown += math.hypot(cell[0] - self.plan[0][0], cell[1] - self.plan[0][1])
            self._passed.add(self.plan[0])
            self.plan = [cell]

    def restart_at(self, cell: Cell) -> None:
        """The vehicle restarted and stands in `cell`: the plan starts again there (what
        was flown stays counted)."""
        self.plan = [cell]
        self._passed = set()

    def between(self, a: Cell, b: Cell) -> list[Cell]:
        """Cells strictly between two visited centres: along the plan, else a straight line."""
        if max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= 1:
            return []
        if a in self.plan and b in self.plan and self.plan.index(a) < self.plan.index(b):
            return self.plan[self.plan.index(a) + 1:self.plan.index(b)]
        out = []
        x, y = a
        while max(abs(x - b[0]), abs(y - b[1])) > 1:
            x += (b[0] > x) - (b[0] < x)
            y += (b[1] > y) - (b[1] < y)
            out.append((x, y))
        return out

    def resume(self, visited: Sequence[Cell], plan: list[Cell] | None,
               flown: float | None) -> None:
        """State after a restart: the last logged plan, then the cells visited since."""
        if plan:
            self.plan = list(plan)
        if flown is not None:
            self.flown = flown
        if not visited:
            return
        cells = list(visited)
        self.flown = sum(step_length(a, b) for a, b in zip(cells, cells[1:], strict=False))
        last = cells[-1]
        self.plan = self.plan[self.plan.index(last):] if last in self.plan else [last]
        self._passed = set(cells[:-1])

    def adopt_mission(self, path: list[Cell]) -> None:
        """After a restart in flight: the vehicle flies `path` (its mission, read back),
        whatever plan the state log last held (the agent may have stopped between logging
        a plan and the vehicle taking its mission). plan[0] stays the last centre reached;
        the cells from it to the mission's first are filled in as `between` does."""
        if not path:
            return
        last = self.plan[0]
        if last in path:
            self.plan = path[path.index(last):]
        else:
            self.plan = [last] + self.between(last, path[0]) + path

    def replace(self, head: list[Cell], path: list[Cell]) -> bool:
        """Adopt head + path as the plan; True if it differs from the one held."""
        new_plan = head + path
        changed = new_plan != self.plan
        self.plan = new_plan
        return changed

    # ------------------------------------------------------------------ origins

    def origin_at_step(self, cell: Cell, next_cell: Cell | None) -> Origin:
        """Lockstep: the vehicle is at `cell`'s centre, or between it and `next_cell`."""
        self.advance_to(cell)
        if next_cell is not None:
            return Origin(next_cell, self.flown + step_length(cell, next_cell), [cell])
        return Origin(cell, self.flown)

    def origin_at(self, pos: GridPos | None, flying: bool, lead_cells: float) -> Origin:
        """Real time: plan from the cell the vehicle will fly to once a new mission is up.

        Parameters
        ----------
        pos : the vehicle's grid position, None if unknown
        flying : armed and flying its mission (on the ground it stays at plan[0])
        lead_cells : cells it flies while the replan and upload run

        Returns
        -------
        Origin; off the plan (a restart, a foreign mission) the cell below the vehicle.
        """
        if pos is not None and flying:
            k, dist = self.segment_at(pos)
            if k is not None and dist <= ON_PLAN_CELLS:
                self.advance_to(self.plan[k])
                if len(self.plan) == 1:
                    return Origin(self.plan[0], self.flown)
                ahead = _centre_distance(self.plan[0], pos) + lead_cells
                j = 1
                run = 0.0
                while j + 1 < len(self.plan) and run + step_length(
                        self.plan[j - 1], self.plan[j]) < ahead:
                    run += step_length(self.plan[j - 1], self.plan[j])
                    j += 1
                flown = self.flown + sum(step_length(a, b) for a, b in
                                         zip(self.plan[:j], self.plan[1:j + 1], strict=True))
                return Origin(self.plan[j], flown, self.plan[:j])
            cell = self.clamp(pos)
            self.advance_to(cell)
            return Origin(cell, self.flown)
        if len(self.plan) > 1 and flying:
            nxt = self.plan[1]
            return Origin(nxt, self.flown + step_length(self.plan[0], nxt), [self.plan[0]])
        return Origin(self.plan[0], self.flown)

    def segment_at(self, pos: GridPos) -> tuple[int | None, float]:
        """Index k of the plan edge plan[k] -> plan[k+1] nearest the vehicle, and how far."""
        if len(self.plan) == 1:
            return 0, _centre_distance(self.plan[0], pos)
        return nearest_edge(self.plan, pos)

    def clamp(self, pos: GridPos) -> Cell:
        """The grid cell below `pos` (the nearest one when outside the grid)."""
        return (min(max(int(math.floor(pos[0])), 0), self.nx - 1),
                min(max(int(math.floor(pos[1])), 0), self.ny - 1))


def waypoint_ahead(path: Sequence[Cell], waypoints: Sequence[Cell], pos: GridPos | None) -> int:
    """Index of the first waypoint of a new mission the vehicle has not passed yet.

    Parameters
    ----------
    path : the planned cells the mission flies
    waypoints : the cells of its NAV_WAYPOINTs (a subsequence of `path`)
    pos : the vehicle's grid position now (it flew on while the mission went up)

    Returns
    -------
    0 when the position is unknown, the waypoint after the path edge the vehicle is on,
    or, off the path (it flew past the origin while the mission went up), the waypoint
    nearest to it: it cuts across rather than turning back.
    """
    if len(waypoints) < 2 or pos is None:
        return 0
    best_j, best_d = nearest_edge(path, pos)
    if best_j is None or best_d > ON_PLAN_CELLS:
        dist = [_centre_distance(c, pos) for c in waypoints]
        return min(range(len(waypoints)), key=lambda k: (dist[k], -k))
    index = {c: i for i, c in enumerate(path)}
    for k, cell in enumerate(waypoints):
        if index.get(cell, -1) > best_j:
            return k
    return len(waypoints) - 1


class TimeRate:
    """Vehicle seconds per wall second, from (wall, vehicle boot time) samples."""

    def __init__(self, window: int = 50, min_span_s: float = 0.2) -> None:
        self._samples: list[tuple[float, float]] = []
        self.window = window
        self.min_span_s = min_span_s

    def add(self, wall_s: float, vehicle_s: float) -> None:
        self._samples.append((wall_s, vehicle_s))
        if len(self._samples) > self.window:
            del self._samples[0]

    @property
    def rate(self) -> float:
        """1.0 until the samples span `min_span_s` of wall time."""
        if len(self._samples) < 2:
            return 1.0
        (w0, b0), (w1, b1) = self._samples[0], self._samples[-1]
        if w1 - w0 <= self.min_span_s:
            return 1.0
        return max((b1 - b0) / (w1 - w0), 0.0)


__all__ = ["Origin", "PlanTracker", "TimeRate", "nearest_edge", "waypoint_ahead"]
