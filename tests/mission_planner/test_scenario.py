"""Scenario files: bundled ones load, bad ones fail with a message naming file and field."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from mission_planner.errors import ScenarioError
from mission_planner.scenario import bundled_names, load_scenario, parse_scenario

BASE: dict[str, Any] = {
    "name": "t",
    "grid": {"nx": 10, "ny": 8, "cell_size_m": 25.0, "origin_lat": 47.0, "origin_lon": 8.0},
    "threat": {"n_hostile": 2, "agents": [[3, 3], [5, 5]]},
    "planner": {"bound": 1.2},
    "fleet": {"altitude_m": 50.0, "speed_mps": 10.0,
              "uav": [{"id": 1, "start": [0, 0], "goal": [9, 7]}]},
}


def variant(path: str, value: Any) -> dict[str, Any]:
    d = copy.deepcopy(BASE)
    node = d
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node.setdefault(k, {})
    node[keys[-1]] = value
    return d


def test_bundled_scenarios_listed_and_load() -> None:
    names = bundled_names()
    assert {"paper", "small", "large"} <= set(names)
    paper = load_scenario("paper")
    assert len(paper.fleet.uavs) == 10 and 20 <= paper.threat.n_hostile <= 30
    large = load_scenario("large")
    assert (large.grid.nx, large.grid.ny) == (1024, 1024) and len(large.fleet.uavs) == 10


def test_defaults() -> None:
    sc = parse_scenario(BASE, "t.toml")
    assert sc.threat.firing_strength == 0.5 and sc.threat.k_n1 == 0.5
    assert sc.planner.mode == "bound" and sc.planner.psi is None
    assert sc.planner.search == "larac"
    assert sc.fleet.uavs[0].speed_mps == 10.0 and sc.fleet.ending == "land"


@pytest.mark.parametrize(("path", "value", "field"), [
    ("grid.colour", "red", "grid.colour"),
    ("threat.agents", [[3, 3], [12, 1]], "threat.agents[1]"),
    ("fleet.uav", [{"id": 1, "start": [2, 2], "goal": [2, 2]}], "fleet.uav[0].goal"),
    ("planner.w", 1.5, "planner.w"),
    ("planner.bound", 0.9, "planner.bound"),
    ("planner.criterion", "speed", "planner.criterion"),
    ("planner.search", "dijkstra", "planner.search"),
    ("planner.search", 3, "planner.search"),
    ("planner.search", "exact", None),
    ("grid.nx", "ten", "grid.nx"),
    ("fleet.uav", [{"id": 1, "start": [0, 0], "goal": [9, 9]}], "fleet.uav[0].goal"),
    ("fleet.uav", [{"id": 1, "start": [0, 0], "goal": [1, 1]},
                   {"id": 1, "start": [0, 1], "goal": [1, 1]}], "fleet.uav"),
    ("intel.occupied", [[1, 1]], None),
])
def test_bad_fields_named(path: str, value: Any, field: str | None) -> None:
    data = variant(path, value)
    if field is None:  # a valid change
        parse_scenario(data, "t.toml")
        return
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data, "t.toml")
    msg = str(exc.value)
    assert msg.startswith("t.toml: ") and field in msg and "\n" not in msg


def test_missing_table_named() -> None:
    d = copy.deepcopy(BASE)
    del d["fleet"]
    with pytest.raises(ScenarioError, match=r"t.toml: fleet: missing table"):
        parse_scenario(d, "t.toml")


def test_malformed_toml(tmp_path: Any) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("[grid\nnx = 3\n")
    with pytest.raises(ScenarioError, match=r"bad.toml: malformed TOML"):
        load_scenario(f)


def test_unknown_name() -> None:
    with pytest.raises(ScenarioError, match="not a bundled scenario"):
        load_scenario("atlantis")
