"""Shared fixtures: the repository and ../shared/ (present in CI, maybe not elsewhere).

Tests that read the reference data beside the clone (QGroundControl's own .plan files)
skip where it is missing, saying which file. CI sets MAVPLAN_REQUIRE_SHARED=1 (.ci/run),
which turns that skip into a failure: a missing file or a moved folder cannot pass there.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]  # the mavplan plugin's own tests run user projects

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REQUIRE_SHARED = "MAVPLAN_REQUIRE_SHARED"


def need_shared(path: Path) -> Path:
    """path if it exists; else skip (or fail, with MAVPLAN_REQUIRE_SHARED=1) naming it."""
    if path.exists():
        return path
    why = f"{path} not present (reference data lives in shared/ beside the clone)"
    if os.environ.get(REQUIRE_SHARED, "") not in ("", "0"):
        pytest.fail(f"{REQUIRE_SHARED} is set but {why}", pytrace=False)
    pytest.skip(why)


@pytest.fixture
def shared_dir() -> Path:
    return need_shared(SHARED)


@pytest.fixture
def shared_file() -> Callable[[str], Path]:
    """shared_file("data/qgc/x.plan"): that file of ../shared/, or skip / fail naming it."""
    return lambda rel: need_shared(SHARED / rel)
