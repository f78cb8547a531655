"""Random habitats (mission_planner/generator.py) and the scenario writer."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from mission_planner.errors import ScenarioError
from mission_planner.generator import GeneratorSpec, generate, parse_generator
from mission_planner.scenario import load_scenario
from mission_planner.scenario_toml import scenario_to_toml

LAYOUTS = [(a, f) for a in ("uniform", "clustered", "rows")
           for f in ("converge", "parallel", "random")]


@pytest.mark.parametrize("layout, fleet", LAYOUTS)
def test_written_scenario_reads_back_the_same(tmp_path: Path, layout: str, fleet: str) -> None:
    sc = generate(GeneratorSpec(layout=layout, fleet=fleet, intel_fraction=0.2), 5)
    f = tmp_path / "g.toml"
    f.write_text(scenario_to_toml(sc))
    assert dataclasses.replace(load_scenario(f), source=sc.source) == sc


def test_same_seed_same_habitat_other_seed_other() -> None:
    spec = GeneratorSpec()
    assert generate(spec, 3) == generate(spec, 3)
    assert generate(spec, 3).threat.agents != generate(spec, 4).threat.agents


@pytest.mark.parametrize("layout, fleet", LAYOUTS)
def test_agents_avoid_starts_and_goals(layout: str, fleet: str) -> None:
    spec = GeneratorSpec(nx=20, ny=15, n_hostile=30, layout=layout, fleet=fleet, n_uavs=6)
    sc = generate(spec, 1)
    ends = {u.start for u in sc.fleet.uavs} | {u.goal for u in sc.fleet.uavs}
    assert len(set(sc.threat.agents)) == sc.threat.n_hostile == 30
    assert not ends & set(sc.threat.agents)
    assert len(sc.fleet.uavs) == 6


def test_rows_lie_across_the_routes() -> None:
    sc = generate(GeneratorSpec(n_hostile=27, rows=3), 0)
    columns = {x for x, _ in sc.threat.agents}
    assert len(columns) <= 3
    assert all(0 < x < sc.grid.nx - 1 for x in columns)


def test_intel_fraction_reveals_agents() -> None:
    sc = generate(GeneratorSpec(n_hostile=20, intel_fraction=0.25), 2)
    assert len(sc.intel.occupied) == 5
    assert set(sc.intel.occupied) <= set(sc.threat.agents)


@pytest.mark.parametrize("table, field", [({"layout": "spiral"}, "generator.layout"),
                                          ({"n_uavs": 0}, "generator.n_uavs"),
                                          ({"n_hostile": 10_000}, "generator.n_hostile"),
                                          ({"size": 3}, "generator.size"),
                                          ({"intel_fraction": 2}, "generator.intel_fraction")])
def test_bad_generator_field_is_named(table: dict[str, object], field: str) -> None:
    with pytest.raises(ScenarioError, match=f"spec.toml: {field}"):
        parse_generator(table, "spec.toml")
