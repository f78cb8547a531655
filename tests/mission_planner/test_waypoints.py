"""Waypoint reduction: straight legs, turns kept, flown polyline stays in the planned cells."""

from __future__ import annotations

import random

import pytest

from mission_planner.geodesy import georef_for
from mission_planner.scenario import Cell, Grid
from mission_planner.waypoints import (
    acceptance_radius_m,
    crossed_cells,
    expand_path,
    reduce_path,
    waypoints_for,
)

STEPS = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]


def random_walk(rng: random.Random, n: int) -> list[Cell]:
    """An 8-connected path with runs (so that reduction has something to merge)."""
    path = [(0, 0)]
    while len(path) < n:
        step = rng.choice(STEPS)
        for _ in range(rng.randint(1, 5)):
            x, y = path[-1]
            path.append((x + step[0], y + step[1]))
    return path


def flown_cells(path: list[Cell], wps: list[Cell]) -> set[Cell]:
    out: set[Cell] = set()
    for a, b in zip(wps[:-1], wps[1:], strict=True):
        out |= crossed_cells((a[0] + 0.5, a[1] + 0.5), (b[0] + 0.5, b[1] + 0.5))
    return out


def test_straight_path_gives_two_waypoints() -> None:
    path = [(i, 3) for i in range(10)]
    assert reduce_path(path) == [(0, 3), (9, 3)]


def test_straight_diagonal_path_gives_two_waypoints() -> None:
    path = [(i, i) for i in range(7)]
    assert reduce_path(path) == [(0, 0), (6, 6)]


def test_l_shaped_path_gives_three_waypoints() -> None:
    path = [(i, 0) for i in range(5)] + [(4, j) for j in range(1, 6)]
    assert reduce_path(path) == [(0, 0), (4, 0), (4, 5)]


def test_start_and_goal_always_kept() -> None:
    assert reduce_path([(2, 2), (3, 3)]) == [(2, 2), (3, 3)]
    assert reduce_path([(2, 2)]) == [(2, 2)]
    zigzag = [(0, 0), (1, 1), (2, 0), (3, 1), (4, 0)]
    assert reduce_path(zigzag) == zigzag


def test_repeated_cells_are_dropped() -> None:
    assert reduce_path([(0, 0), (0, 0), (1, 0), (2, 0), (2, 0)]) == [(0, 0), (2, 0)]


def test_max_leg_splits_long_runs_at_path_cells() -> None:
    path = [(i, 0) for i in range(11)]
    # 10 m cells, legs of at most 30 m: every third cell
    assert reduce_path(path, cell_size_m=10.0, max_leg_m=30.0) == [
        (0, 0), (3, 0), (6, 0), (9, 0), (10, 0)]


def test_max_leg_measures_diagonal_steps_longer() -> None:
    path = [(i, i) for i in range(5)]
    # a diagonal step is 14.1 m: 30 m allows two steps per leg
    assert reduce_path(path, cell_size_m=10.0, max_leg_m=30.0) == [(0, 0), (2, 2), (4, 4)]


def test_max_leg_shorter_than_a_step_keeps_every_cell() -> None:
    path = [(i, 0) for i in range(4)]
    assert reduce_path(path, cell_size_m=10.0, max_leg_m=5.0) == path


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("max_leg", [0.0, 25.0])
def test_flown_polyline_never_leaves_planned_cells(seed: int, max_leg: float) -> None:
    rng = random.Random(seed)
    path = random_walk(rng, 60)
    wps = reduce_path(path, cell_size_m=10.0, max_leg_m=max_leg)
    assert wps[0] == path[0] and wps[-1] == path[-1]
    assert set(wps) <= set(path)
    assert flown_cells(path, wps) <= set(path)


def test_crossed_cells_detects_leaving_the_path() -> None:
    # an L flown as one diagonal cuts the corner through (1, 1): the checker must see it
    path = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    assert flown_cells(path, [(0, 0), (2, 2)]) == {(0, 0), (1, 1), (2, 2)}
    # a diagonal touches only the corners of its neighbours, never their inside
    assert crossed_cells((0.5, 0.5), (3.5, 3.5)) == {(0, 0), (1, 1), (2, 2), (3, 3)}


def test_acceptance_radius_is_a_quarter_cell_capped_at_255() -> None:
    assert acceptance_radius_m(40.0) == 10.0
    assert acceptance_radius_m(2000.0) == 255.0
    with pytest.raises(ValueError):
        acceptance_radius_m(0.0)


def test_waypoints_sit_at_cell_centres() -> None:
    grid = Grid(nx=20, ny=20, cell_size_m=40.0, origin_lat=47.0, origin_lon=8.0,
                heading_deg=33.0)
    path = [(i, 0) for i in range(5)] + [(4, j) for j in range(1, 4)]
    wps = waypoints_for(grid, path, altitude_m=60.0)
    assert [w.cell for w in wps] == [(0, 0), (4, 0), (4, 3)]
    for w in wps:
        assert (w.lat, w.lon) == georef_for(grid).cell_center(w.cell)
        assert w.alt_m == 60.0 and w.accept_radius_m == 10.0


@pytest.mark.parametrize("seed", range(20))
def test_expand_path_inverts_reduce_path(seed: int) -> None:
    rng = random.Random(seed)
    path = random_walk(rng, 40)
    assert expand_path(reduce_path(path)) == path
    assert expand_path(reduce_path(path, 10.0, max_leg_m=25.0)) == path


def test_expand_path_refuses_a_leg_off_the_grid_directions() -> None:
    assert expand_path([(0, 0), (2, 1)]) is None
    assert expand_path([(0, 0), (0, 0), (3, 3)]) == [(0, 0), (1, 1), (2, 2), (3, 3)]
    assert expand_path([]) == []
