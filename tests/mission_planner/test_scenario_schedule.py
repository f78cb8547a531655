"""`[[planner.change]]` in scenario files: read, checked field by field, written back."""

from __future__ import annotations

import copy
import tomllib
from typing import Any

import pytest

from mission_planner.errors import ScenarioError
from mission_planner.planner_change import PlannerChange
from mission_planner.scenario import load_scenario, parse_scenario
from mission_planner.scenario_toml import scenario_to_toml

BASE: dict[str, Any] = {
    "name": "t",
    "grid": {"nx": 10, "ny": 8, "cell_size_m": 25.0, "origin_lat": 47.0, "origin_lon": 8.0},
    "threat": {"n_hostile": 2, "agents": [[3, 3], [5, 5]]},
    "planner": {"w": 1.0},
    "fleet": {"altitude_m": 50.0, "speed_mps": 10.0,
              "uav": [{"id": 1, "start": [0, 0], "goal": [9, 7]},
                      {"id": 2, "start": [0, 7], "goal": [9, 0]}]},
}


def with_changes(*changes: dict[str, Any]) -> dict[str, Any]:
    d = copy.deepcopy(BASE)
    d["planner"]["change"] = list(changes)
    return d


def test_schedule_is_read_in_file_order() -> None:
    sc = parse_scenario(with_changes({"t_s": 30, "w": 0}, {"t_s": 10.0, "uav": 2, "bound": 1.2},
                                     {"t_s": 40, "psi": "auto", "criterion": "distance"}),
                        "t.toml")
    assert sc.schedule == (PlannerChange(t_s=30.0, w=0.0),
                           PlannerChange(t_s=10.0, uav=2, bound=1.2),
                           PlannerChange(t_s=40.0, psi=0.0, criterion="distance"))


def test_no_changes_gives_an_empty_schedule() -> None:
    assert parse_scenario(BASE, "t.toml").schedule == ()


@pytest.mark.parametrize(("changes", "message"), [
    ([{"t_s": 1, "w": 0}, {"t_s": 2, "w": 1.5}],
     "t.toml: planner.change[1].w: must be within [0, 1], or -1 to use the bound, got 1.5"),
    ([{"t_s": 1, "w": "fast"}], "t.toml: planner.change[0].w: must be a number, got 'fast'"),
    ([{"w": 0}], "t.toml: planner.change[0].t_s: missing field"),
    ([{"t_s": -1, "w": 0}], "t.toml: planner.change[0].t_s: must be >= 0, got -1"),
    ([{"t_s": 1, "uav": 7, "w": 0}], "t.toml: planner.change[0].uav: no UAV 7 in the fleet"),
    ([{"t_s": 1, "bound": 0.5}], "t.toml: planner.change[0].bound: must be >= 1, or 0 for no "
                                 "bound, got 0.5"),
    ([{"t_s": 1, "w": 0.5, "bound": 1.2}], "t.toml: planner.change[0].bound: cannot be set"),
    ([{"t_s": 1, "criterion": "speed"}], "t.toml: planner.change[0].criterion: must be one of"),
    ([{"t_s": 1, "cost": 2}], "t.toml: planner.change[0].cost: must be a string, got 2"),
    ([{"t_s": 1, "w_step": 0}], "t.toml: planner.change[0].w_step: must be within (0, 1]"),
    ([{"t_s": 1, "psi": -2}], "t.toml: planner.change[0].psi: must be >= 0, got -2"),
    ([{"t_s": 1}], "t.toml: planner.change[0]: sets nothing"),
    ([{"t_s": 1, "colour": "red"}], "t.toml: planner.change[0].colour: unknown field"),
    ([{"t_s": 5, "w": -1}], "t.toml: planner.change[0].w: -1 (use the bound) needs a bound"),
])
def test_bad_change_names_file_and_field(changes: list[dict[str, Any]], message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(with_changes(*changes), "t.toml")
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_bound_set_earlier_makes_use_the_bound_valid() -> None:
    sc = parse_scenario(with_changes({"t_s": 9, "w": -1}, {"t_s": 4, "bound": 1.3}), "t.toml")
    assert len(sc.schedule) == 2


def test_planner_change_must_be_tables() -> None:
    d = copy.deepcopy(BASE)
    d["planner"]["change"] = 3
    with pytest.raises(ScenarioError, match=r"^t.toml: planner.change: must hold"):
        parse_scenario(d, "t.toml")


def test_schedule_round_trips_through_toml() -> None:
    sc = parse_scenario(with_changes({"t_s": 30, "w": 0}, {"t_s": 10.5, "uav": 2, "w": -1,
                                                           "bound": 1.2, "cost": "survival"},
                                     {"t_s": 40, "psi": 2, "w_step": 0.05}), "t.toml")
    again = parse_scenario(tomllib.loads(scenario_to_toml(sc)), "t.toml")
    assert again.schedule == sc.schedule


def test_bundled_paper_late_switches_to_w0_once() -> None:
    sc = load_scenario("paper-late")
    assert sc.planner.fixed_w == 1.0 and sc.planner.mode == "fixed"
    assert [(c.uav, c.w) for c in sc.schedule] == [(None, 0.0)]
    assert sc.grid == load_scenario("paper").grid
