"""sweep.py's thread count, for what the searches' results cannot show: the cores, capped
at 4, unless `MAVPLAN_PLANNER_THREADS` names a positive count."""

from __future__ import annotations

import os

import pytest

from mission_planner.sweep import THREADS_ENV, Planner, default_workers


@pytest.mark.parametrize(("cores", "expected"), [(None, 1), (1, 1), (2, 2), (4, 4), (8, 4)])
def test_default_workers_are_the_cores_at_most_four(
        monkeypatch: pytest.MonkeyPatch, cores: int | None, expected: int) -> None:
    monkeypatch.delenv(THREADS_ENV, raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: cores)
    assert default_workers() == expected
    assert Planner(0.01).workers == expected


@pytest.mark.parametrize("raw", ["0", "", "  ", "-2", "two", "1.5"])
def test_a_thread_count_that_is_not_positive_is_ignored(
        monkeypatch: pytest.MonkeyPatch, raw: str) -> None:
    monkeypatch.setenv(THREADS_ENV, raw)
    monkeypatch.setattr(os, "cpu_count", lambda: 3)
    assert default_workers() == 3


@pytest.mark.parametrize(("raw", "expected"), [("1", 1), (" 6 ", 6), ("12", 12)])
def test_a_positive_thread_count_is_taken_as_given(
        monkeypatch: pytest.MonkeyPatch, raw: str, expected: int) -> None:
    monkeypatch.setenv(THREADS_ENV, raw)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert default_workers() == expected
    assert Planner(0.01).workers == expected


def test_the_variable_is_named_for_users() -> None:
    assert THREADS_ENV == "MAVPLAN_PLANNER_THREADS"  # docs/experiments.md names it
