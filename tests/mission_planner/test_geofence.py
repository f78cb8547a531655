"""Geofence polygons: one outline per 4-connected component, holes cut, exact coverage."""

from __future__ import annotations

import random

import pytest

from mission_planner.geodesy import georef_for
from mission_planner.geofence import build_fence, cell_polygons, fence_polygons
from mission_planner.mission_check import check
from mission_planner.mission_items import deg_to_e7
from mission_planner.scenario import Cell
from tests.mission_planner.test_mission_builder import make_scenario


def inside(poly: list[tuple[int, int]], px: float, py: float) -> bool:
    """Crossing-number point-in-polygon (what PX4 does with fence polygons)."""
    c = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i - 1], poly[i]
        if (y1 > py) != (y2 > py) and px < x1 + (py - y1) * (x2 - x1) / (y2 - y1):
            c = not c
    return c


def covered(polys: list[list[tuple[int, int]]], nx: int, ny: int) -> set[Cell]:
    return {(x, y) for x in range(nx) for y in range(ny)
            if any(inside(p, x + 0.5, y + 0.5) for p in polys)}


def signed_area2(p: list[tuple[int, int]]) -> int:
    return sum(p[i - 1][0] * p[i][1] - p[i][0] * p[i - 1][1] for i in range(len(p)))


def test_single_cell_is_a_square_clockwise() -> None:
    (poly,) = cell_polygons([(3, 4)])
    assert sorted(poly) == [(3, 4), (3, 5), (4, 4), (4, 5)]
    assert signed_area2(poly) < 0


def test_adjacent_cells_merge_into_one_polygon() -> None:
    assert len(cell_polygons([(0, 0), (1, 0), (2, 0)])) == 1
    (poly,) = cell_polygons([(0, 0), (1, 0), (2, 0)])
    assert len(poly) == 4  # collinear vertices merged
    (lshape,) = cell_polygons([(0, 0), (1, 0), (1, 1)])
    assert len(lshape) == 6


def test_diagonal_neighbours_are_separate_zones() -> None:
    assert len(cell_polygons([(0, 0), (1, 1)])) == 2


def test_ring_with_hole_is_cut_and_leaves_the_hole_free() -> None:
    ring = [(x, y) for x in range(2, 6) for y in range(2, 6) if not (3 <= x <= 4 and 3 <= y <= 4)]
    polys = cell_polygons(ring)
    assert len(polys) >= 2
    assert covered(polys, 10, 10) == set(ring)
    for p in polys:
        assert len(set(p)) == len(p) and signed_area2(p) < 0


def test_self_touching_component_is_split_at_the_corner() -> None:
    cells = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 1)]  # touches at (1, 2)
    polys = cell_polygons(cells)
    for p in polys:
        assert len(set(p)) == len(p)
    assert covered(polys, 5, 5) == set(cells)


@pytest.mark.parametrize("seed", range(25))
def test_random_blobs_are_covered_exactly(seed: int) -> None:
    rng = random.Random(seed)
    cells = {(rng.randrange(12), rng.randrange(12)) for _ in range(rng.randint(5, 70))}
    polys = cell_polygons(cells)
    assert covered(polys, 12, 12) == cells
    for p in polys:
        assert len(p) >= 4 and len(set(p)) == len(p)
        assert signed_area2(p) < 0


def test_fence_items_follow_qgc_and_mavsdk_conventions() -> None:
    s = make_scenario()
    items = build_fence(s, [(3, 4), (4, 4)])
    assert len(items) == 4
    assert [it.seq for it in items] == [0, 1, 2, 3]
    assert [it.current for it in items] == [1, 0, 0, 0]
    for it in items:
        assert (it.command, it.frame, it.mission_type, it.autocontinue) == (5002, 0, 1, 0)
        assert it.param1 == 4.0 and it.z == 0.0
    georef = georef_for(s.grid)
    corners = {(deg_to_e7(la), deg_to_e7(lo)) for la, lo in
               (georef.corner_latlon(u, v) for u, v in [(3, 4), (5, 4), (5, 5), (3, 5)])}
    assert {(it.x, it.y) for it in items} == corners
    assert check(items, "px4") == []


def test_n1_ring_grows_each_zone() -> None:
    s = make_scenario()
    (poly,) = [p.vertices for p in fence_polygons(s, [(5, 5)], n1_ring_=True)]
    assert len(poly) == 12  # a plus sign
    assert covered([list(poly)], 12, 10) == {(5, 5), (4, 5), (6, 5), (5, 4), (5, 6)}


def test_n1_ring_is_clipped_to_the_grid() -> None:
    s = make_scenario()
    (poly,) = [p.vertices for p in fence_polygons(s, [(0, 0)], n1_ring_=True)]
    assert covered([list(poly)], 12, 10) == {(0, 0), (1, 0), (0, 1)}


def test_inclusion_polygon_surrounds_the_territory_first() -> None:
    s = make_scenario()
    items = build_fence(s, [(3, 3)], inclusion=True)
    inc = [it for it in items if it.command == 5001]
    assert items[:4] == inc and len(inc) == 4
    georef = georef_for(s.grid)
    want = {(deg_to_e7(la), deg_to_e7(lo)) for la, lo in
            (georef.corner_latlon(u, v) for u, v in [(0, 0), (12, 0), (12, 10), (0, 10)])}
    assert {(it.x, it.y) for it in inc} == want
    assert check(items, "px4") == []


def test_keep_clear_cells_are_not_fenced() -> None:
    s = make_scenario()
    polys = fence_polygons(s, [(5, 5)], n1_ring_=True, keep_clear=[(4, 5), (5, 5)])
    assert covered([list(p.vertices) for p in polys], 12, 10) == {(6, 5), (5, 4), (5, 6)}


def test_no_cells_no_fence() -> None:
    assert build_fence(make_scenario(), []) == []


def test_comb_with_many_holes_is_cut_exactly() -> None:
    # a 3-row strip with a hole in every other column of its middle row
    cells = {(x, y) for x in range(41) for y in range(3)} - {(x, 1) for x in range(1, 40, 2)}
    polys = cell_polygons(cells)
    assert covered(polys, 41, 3) == cells
    wide = {(x, y) for x in range(3001) for y in range(3)} - {(x, 1) for x in range(1, 3000, 2)}
    assert sum(len(p) for p in cell_polygons(wide)) >= 4 * 1500  # no recursion limit hit
