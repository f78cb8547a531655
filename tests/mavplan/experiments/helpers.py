"""Tiny specs and process helpers for the experiment tests."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from mavplan.experiments.results import ResultStore
from mavplan.experiments.spec import load_spec
from mavplan.experiments.tasks import expand, run_task

TINY = """name = "tiny"
seeds = SEEDS

[[generator]]
name = "g"
nx = 10
ny = 8
cell_size_m = 30.0
n_hostile = 5
layout = "uniform"
fleet = "converge"
n_uavs = 2

[factors]
w = [1.0, 0.0]
bound = [1.3]
FACTORS
"""


def write_spec(folder: Path, seeds: int = 2, factors: str = "") -> Path:
    path = folder / "tiny.toml"
    path.write_text(TINY.replace("SEEDS", str(seeds)).replace("FACTORS", factors))
    return path


def serial_rows(spec: Path) -> list[dict[str, object]]:
    rows = [r for t in expand(load_spec(str(spec))) for r in run_task(t)]
    return sorted(rows, key=lambda r: (str(r["task"]), int(r["uav"])))


def stored_rows(out: Path) -> list[dict[str, object]]:
    return ResultStore(out).read().to_pylist()


def mavplan(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mavplan", *args], capture_output=True,
                          text=True, timeout=timeout)

