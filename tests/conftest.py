"""Shared fixtures: the repository and ../shared/ (present in CI, maybe not elsewhere)."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]  # the mavplan plugin's own tests run user projects

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} not present (reference data lives beside the clone)")
    return SHARED
