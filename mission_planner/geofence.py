"""Known-occupied cells to a MAVLink geofence (docs/missions.md#geofence).

Each 4-connected component of occupied cells becomes one exclusion polygon: its outline
on the grid, traced along cell edges with collinear vertices merged, clockwise as QGC's
.plan documentation asks (seen from above, x east, y north). Vertices are the cell
corners mapped to WGS84 with the grid georeference (docs/model.md#habitat).

Holes: a MAVLink fence polygon cannot have a hole, and filling the hole would fence free
cells the planner may route through. A component whose outline is not one simple loop
(it encloses free cells, or touches itself at a corner) is therefore cut along the grid
column through a hole (or through the touching corner), the one nearest the component's
middle so that cuts stay shallow, and each side is handled again;
the pieces cover exactly the occupied cells and share only edges. Pieces of one
component are then separate polygons that abut.

Items follow what QGroundControl sends and MAVSDK's importer yields: mission_type FENCE,
frame MAV_FRAME_GLOBAL (0), degE7 x/y, z 0, param1 = vertex count on every vertex,
autocontinue 0, current = 1 on the first item only.

Options: n1_ring grows every zone by the N1 (edge-neighbour) ring of each occupied cell;
inclusion adds first an inclusion polygon around the whole territory (inclusion group 0).
Cells in keep_clear (for instance the UAV's own planned path) are never fenced, since a
fence over a planned cell would make the mission breach it.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass

from mission_planner.geodesy import georef_for
from mission_planner.mission_items import (
    CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    FRAME_GLOBAL,
    MISSION_TYPE_FENCE,
    MissionItem,
    deg_to_e7,
    f32,
    renumber,
)
from mission_planner.scenario import Cell, Grid, Scenario

log = logging.getLogger(__name__)

Vertex = tuple[int, int]  # cell corner, grid units


@dataclass(frozen=True)
class FencePolygon:
    """One polygon in grid-corner coordinates, clockwise, no repeated first vertex."""

    vertices: tuple[Vertex, ...]
    inclusion: bool


def components(cells: Iterable[Cell]) -> list[list[Cell]]:
    """4-connected components, each sorted, in order of their smallest cell."""
    todo = set(cells)
    out: list[list[Cell]] = []
    for seed in sorted(todo):
        if seed not in todo:
            continue
        todo.discard(seed)
        comp = [seed]
        stack = [seed]
        while stack:
            x, y = stack.pop()
            for n in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if n in todo:
                    todo.discard(n)
                    comp.append(n)
                    stack.append(n)
        out.append(sorted(comp))
    return out


def _boundary_loops(cells: set[Cell]) -> list[list[Vertex]]:
    """Closed loops of boundary edges, occupied side on the left (counter-clockwise outer).

    At a corner where two occupied cells touch only diagonally the tracer turns left, so
    the two stay apart (4-connectivity); a component touching itself that way yields a
    loop that visits the corner twice, which the caller detects.
    """
    edges: set[tuple[Vertex, Vertex]] = set()
    for x, y in cells:
        if (x, y - 1) not in cells:
            edges.add(((x, y), (x + 1, y)))
        if (x + 1, y) not in cells:
            edges.add(((x + 1, y), (x + 1, y + 1)))
        if (x, y + 1) not in cells:
            edges.add(((x + 1, y + 1), (x, y + 1)))
        if (x - 1, y) not in cells:
            edges.add(((x, y + 1), (x, y)))
    outgoing: dict[Vertex, list[Vertex]] = {}
    for a, b in edges:
        outgoing.setdefault(a, []).append(b)

    def successor(edge: tuple[Vertex, Vertex]) -> tuple[Vertex, Vertex]:
        a, b = edge
        outs = outgoing[b]
        if len(outs) == 1:
            return (b, outs[0])
        dx, dy = b[0] - a[0], b[1] - a[1]
        left = (b[0] - dy, b[1] + dx)
        return (b, left if left in outs else outs[0])

    loops: list[list[Vertex]] = []
    used: set[tuple[Vertex, Vertex]] = set()
    for first in sorted(edges):  # the first loop found starts at the outline's lowest vertex
        if first in used:
            continue
        loop: list[Vertex] = []
        e = first
        while True:
            used.add(e)
            loop.append(e[0])
            e = successor(e)
            if e == first:
                break
        loops.append(loop)
    return loops


def _simplify(loop: list[Vertex]) -> list[Vertex]:
    """Drop vertices in the middle of straight edges."""
    n = len(loop)
    out = []
    for i in range(n):
        a, b, c = loop[i - 1], loop[i], loop[(i + 1) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if cross != 0:
            out.append(b)
    return out


def _area2(loop: list[Vertex]) -> int:
    return sum(loop[i - 1][0] * loop[i][1] - loop[i][0] * loop[i - 1][1]
               for i in range(len(loop)))


def cell_polygons(cells: Iterable[Cell]) -> list[list[Vertex]]:
    """Simple polygons (clockwise, grid corners) covering exactly `cells`, one per piece."""
    out: list[list[Vertex]] = []
    todo = [set(c) for c in reversed(components(cells))]
    while todo:  # a worklist, not recursion: cuts can nest as deep as the grid is wide
        comp = todo.pop()
        loop, cut = _outline_or_cut(comp)
        if loop is not None:
            out.append(loop)
            continue
        left = {c for c in comp if c[0] < cut}
        right = comp - left
        if not left or not right:  # cannot happen for a hole or a pinch
            raise AssertionError(f"cannot split component at column {cut}")
        pieces = components(left) + components(right)
        todo.extend(set(p) for p in reversed(pieces))
    return out


def _outline_or_cut(comp: set[Cell]) -> tuple[list[Vertex] | None, int]:
    """The clockwise outline of a hole-free, non-self-touching component, or where to cut it."""
    loops = _boundary_loops(comp)
    outer = [lp for lp in loops if _area2(lp) > 0]
    holes = [lp for lp in loops if _area2(lp) < 0]
    # cut columns: a hole's first column (cells x < cut | x >= cut), or the x of a corner
    # where the component touches itself; the one nearest the middle keeps cuts shallow
    cuts = [min(v[0] for v in h) for h in holes]
    if not cuts:
        seen: set[Vertex] = set()
        for v in outer[0]:
            if v in seen:
                cuts.append(v[0])
            seen.add(v)
    if not cuts:
        return _simplify(outer[0])[::-1], 0  # counter-clockwise -> clockwise
    xs = [c[0] for c in comp]
    mid = (min(xs) + max(xs) + 1) / 2
    return None, min(cuts, key=lambda c: (abs(c - mid), c))


def n1_ring(cells: Iterable[Cell], grid: Grid) -> set[Cell]:
    """The cells plus their edge neighbours inside the grid (docs/model.md#danger-kernel, ring
    N1)."""
    out: set[Cell] = set()
    for x, y in cells:
        for c in ((x, y), (x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if grid.contains(c):
                out.add(c)
    return out


def fence_polygons(scenario: Scenario, occupied: Iterable[Cell], n1_ring_: bool = False,
                   inclusion: bool = False, keep_clear: Iterable[Cell] = ()) -> list[FencePolygon]:
    """The fence as polygons in grid-corner coordinates (inclusion first)."""
    grid = scenario.grid
    occ = {c for c in occupied if grid.contains(c)}
    zone = n1_ring(occ, grid) if n1_ring_ else set(occ)
    clear = set(keep_clear)
    if clear & occ:
        log.warning("fence: %d occupied cell(s) lie on the planned path and are left unfenced",
                    len(clear & occ))
    zone -= clear
    polys: list[FencePolygon] = []
    if inclusion:
        polys.append(FencePolygon(((0, 0), (0, grid.ny), (grid.nx, grid.ny), (grid.nx, 0)),
                                  True))
    polys.extend(FencePolygon(tuple(p), False) for p in cell_polygons(zone))
    return polys


def polygons_to_items(grid: Grid, polys: Iterable[FencePolygon]) -> list[MissionItem]:
    georef = georef_for(grid)
    items: list[MissionItem] = []
    for poly in polys:
        cmd = (CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if poly.inclusion
               else CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        n = len(poly.vertices)
        us = [float(v[0]) for v in poly.vertices]
        vs = [float(v[1]) for v in poly.vertices]
        lats, lons = georef.grid_to_latlon(us, vs)
        for la, lo in zip(lats, lons, strict=True):
            items.append(MissionItem(seq=0, frame=FRAME_GLOBAL, command=cmd, current=0,
                                     autocontinue=0, param1=f32(n), param2=0.0, param3=0.0,
                                     param4=0.0, x=deg_to_e7(float(la)), y=deg_to_e7(float(lo)),
                                     z=0.0, mission_type=MISSION_TYPE_FENCE))
    return renumber(items, 0) if items else []


def build_fence(scenario: Scenario, occupied: Iterable[Cell], n1_ring: bool = False,
                inclusion: bool = False, keep_clear: Iterable[Cell] = ()) -> list[MissionItem]:
    """FENCE items for the known-occupied cells (see the module docstring)."""
    polys = fence_polygons(scenario, occupied, n1_ring, inclusion, keep_clear)
    return polygons_to_items(scenario.grid, polys)
