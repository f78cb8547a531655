"""The exact resource-constrained search against brute force over every simple path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission_planner.exact import ExactSearchTooLarge, exact_path
from mission_planner.plans import PlanRequest
from mission_planner.scenario import Cell
from mission_planner.search import octile
from tests.mission_planner.reference_model import simple_paths

SQ2 = math.sqrt(2.0)


def measure(danger: np.ndarray, path: list[Cell]) -> tuple[float, float]:
    length = sum(SQ2 if a[0] != b[0] and a[1] != b[1] else 1.0
                 for a, b in zip(path, path[1:], strict=False))
    return length, float(sum(danger[y, x] for x, y in path[1:]))


@pytest.mark.parametrize("seed", range(12))
def test_exact_equals_brute_force_on_tiny_grids(seed: int) -> None:
    rng = np.random.default_rng(seed)
    nx, ny = (3, 3) if seed % 2 else (4, 3)
    danger = np.round(rng.random((ny, nx)), 2)
    start, goal = (0, int(rng.integers(0, ny))), (nx - 1, int(rng.integers(0, ny)))
    bound = [1.0, 1.2, 1.5, 2.5][seed % 4]
    budget = bound * octile(start, goal)
    fits = [measure(danger, p) for p in simple_paths(start, goal, nx, ny)]
    best = min(r for length, r in fits if length <= budget + 1e-9)
    got = exact_path(danger, PlanRequest(start, goal, budget), 0.1)
    assert got.chosen.length <= budget + 1e-9
    assert got.chosen.risk == pytest.approx(best, abs=1e-12)
    assert got.gap == 0.0


def test_exact_refuses_a_large_grid() -> None:
    danger = np.zeros((200, 200))
    with pytest.raises(ExactSearchTooLarge, match="search exact"):
        exact_path(danger, PlanRequest((0, 0), (199, 199), 300.0), 0.1)
