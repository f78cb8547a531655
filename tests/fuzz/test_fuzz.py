"""The CI pass of the fuzzers: a few seconds per target, fixed seed (make fuzz runs long)."""

from __future__ import annotations

import pytest

from tests.fuzz import targets

atheris = pytest.importorskip("atheris", reason="atheris (test extra) is not installed")

SECONDS = 2


@pytest.mark.parametrize("target", sorted(targets.TARGETS))
def test_short_fuzz_pass_finds_nothing(target: str) -> None:
    from tests.fuzz.run import fuzz

    r = fuzz(target, SECONDS, seed=12)
    assert r.findings == [], r.log[-2000:]
    assert r.returncode == 0, r.log[-2000:]
    assert r.executions > 0


@pytest.mark.parametrize("target", sorted(targets.TARGETS))
def test_every_seed_input_passes_its_target(target: str) -> None:
    seeds = targets.SEEDS()[target]
    assert seeds
    for data in seeds:
        targets.TARGETS[target](data)


def test_runner_refuses_a_bad_duration() -> None:
    import subprocess
    import sys
    from pathlib import Path

    proc = subprocess.run([sys.executable, "-m", "tests.fuzz.run", "--seconds", "0"],
                          capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].endswith("--seconds: must be > 0, got 0")
