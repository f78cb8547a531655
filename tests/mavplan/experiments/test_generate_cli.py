"""`mavplan generate SPEC --seed N -o FILE.toml`."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from mavplan.cli import main
from mission_planner.generator import generate, parse_generator
from mission_planner.scenario import PlannerConfig, load_scenario
from mission_planner.simulate import RunConfig, simulate

GEN = """[generator]
name = "hab"
nx = 12
ny = 9
n_hostile = 6
layout = "clustered"
clusters = 2
n_uavs = 3
"""


def test_generate_writes_a_scenario_that_reads_back(tmp_path: Path) -> None:
    spec = tmp_path / "gen.toml"
    spec.write_text(GEN)
    out = tmp_path / "hab.toml"
    assert main(["generate", str(spec), "--seed", "7", "-o", str(out)]) == 0
    import tomllib

    expected = generate(parse_generator(tomllib.loads(GEN)["generator"], "gen.toml"), 7)
    back = load_scenario(out)
    assert dataclasses.replace(back, source=expected.source) == expected
    assert simulate(back, RunConfig(PlannerConfig(w=1.0))).uavs[0].arrived


def test_generate_from_a_bundled_spec(tmp_path: Path) -> None:
    out = tmp_path / "p.toml"
    assert main(["generate", "paper-table2", "--seed", "3", "-o", str(out)]) == 0
    assert load_scenario(out).name == "paperlike-3"


@pytest.mark.parametrize("args, needle", [
    (["--seed", "-1", "-o", "x.toml"], "--seed: must be >= 0"),
    (["--seed", "1", "-o", "x.txt"], "-o: the scenario file must end in .toml"),
    (["--seed", "1", "-o", "x.toml", "--generator", "other"], "--generator: "),
])
def test_bad_generate_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                            args: list[str], needle: str) -> None:
    spec = tmp_path / "gen.toml"
    spec.write_text(GEN)
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    assert main(["generate", str(spec), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not (tmp_path / "x.toml").exists()
