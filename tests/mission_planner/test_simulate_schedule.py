"""`simulate` following a schedule of planner changes (docs/model.md#planner-changes)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from mission_planner.errors import ScenarioError
from mission_planner.planner_change import PlannerChange
from mission_planner.scenario import CommsConfig, PlannerConfig, Scenario, load_scenario
from mission_planner.schedule import model_time_s
from mission_planner.search import SQRT2
from mission_planner.simulate import RunConfig, simulate


@pytest.fixture(scope="module")
def small() -> Scenario:
    return load_scenario("small")


def rows(result: object) -> list[dict[str, object]]:
    return [u.to_json() for u in result.uavs]  # type: ignore[attr-defined]


def test_change_at_take_off_equals_flying_it_from_the_start(small: Scenario) -> None:
    sc = replace(small, schedule=(PlannerChange(t_s=0.0, w=0.2),))
    got = simulate(sc, RunConfig(PlannerConfig(w=0.9)))
    assert rows(got) == rows(simulate(small, RunConfig(PlannerConfig(w=0.2))))
    assert [c.applied_s for c in got.changes] == [0.0] * len(small.fleet.uavs)


def test_change_to_the_settings_in_force_changes_nothing(small: Scenario) -> None:
    sc = replace(small, schedule=(PlannerChange(t_s=5.0, w=0.5),))
    got = simulate(sc, RunConfig(PlannerConfig(w=0.5)))
    assert rows(got) == rows(simulate(small, RunConfig(PlannerConfig(w=0.5))))
    assert {c.effect for c in got.changes} == {"no change"}


def test_change_alters_flights_only_after_it_takes_effect(small: Scenario) -> None:
    before = simulate(small, RunConfig(PlannerConfig(w=1.0)))
    got = simulate(replace(small, schedule=(PlannerChange(t_s=6.0, w=0.0),)),
                   RunConfig(PlannerConfig(w=1.0)))
    assert got.changes and all(c.effect == "w 1 -> 0" for c in got.changes)
    assert rows(got) != rows(before)
    # the flights agree until the first UAV adopted the change
    first = min(c.applied_s for c in got.changes)
    for uid, visits in got.visits.items():
        assert [v for v in visits if v[0] <= first] == [
            v for v in before.visits[uid] if v[0] <= first]


def test_change_takes_effect_at_first_centre_at_or_after_t_s(small: Scenario) -> None:
    got = simulate(replace(small, schedule=(PlannerChange(t_s=6.0, w=0.0),)),
                   RunConfig(PlannerConfig(w=1.0)))
    step_s = small.grid.cell_size_m / small.fleet.speed_mps * SQRT2  # the longest edge
    for c in got.changes:
        u = next(u for u in got.uavs if u.id == c.uav)
        prefix = u.path[:u.path.index(c.cell) + 1]
        assert c.applied_s == model_time_s(prefix, small.grid.cell_size_m,
                                           small.uav(c.uav).speed_mps)
        assert 6.0 <= c.applied_s < 6.0 + step_s


def test_change_for_one_uav_reaches_only_it(small: Scenario) -> None:
    got = simulate(replace(small, schedule=(PlannerChange(t_s=4.0, uav=2, bound=1.5),)),
                   RunConfig(PlannerConfig(w=0.5)))
    assert [(c.uav, c.effect) for c in got.changes] == [(2, "w 0.5 -> bound 1.5")]


def test_changes_are_in_the_json(small: Scenario) -> None:
    got = simulate(replace(small, schedule=(PlannerChange(t_s=4.0, uav=1, w=0.0),)),
                   RunConfig(PlannerConfig(w=0.5)))
    doc = got.to_json()["changes"]
    assert isinstance(doc, list) and doc[0]["uav"] == 1 and doc[0]["effect"] == "w 0.5 -> 0"
    assert set(doc[0]) == {"uav", "t_s", "applied_s", "cell", "effect"}


def test_schedule_with_comms_is_refused(small: Scenario) -> None:
    sc = replace(small, comms=CommsConfig(), schedule=(PlannerChange(t_s=1.0, w=0.0),))
    with pytest.raises(ScenarioError, match="planner.change: not supported with"):
        simulate(sc, RunConfig(PlannerConfig(w=0.5)))


def test_paper_late_second_half_is_shorter_than_at_w1() -> None:
    """The bundled example: after the switch to w = 0 every UAV flies a shorter rest of
    its trip than `paper` at w = 1 throughout, from the same cell at the same time."""
    late_sc = load_scenario("paper-late")
    late = simulate(late_sc, RunConfig.from_scenario(late_sc))
    w1 = simulate(replace(late_sc, schedule=()), RunConfig(PlannerConfig(w=1.0)))
    assert len(late.changes) == len(late_sc.fleet.uavs)
    for c in late.changes:
        a = next(u for u in late.uavs if u.id == c.uav)
        b = next(u for u in w1.uavs if u.id == c.uav)
        k = a.path.index(c.cell)
        assert a.path[:k + 1] == b.path[:k + 1] and a.arrived and b.arrived
        assert a.distance_cells < b.distance_cells   # same first part: the rest is shorter
        assert a.safety_truth <= b.safety_truth      # and no safer
