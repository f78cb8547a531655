"""One UAV following a schedule: when changes take effect, their records, the clock."""

from __future__ import annotations

import pytest

from mission_planner.errors import InputError
from mission_planner.planner_change import PlannerChange
from mission_planner.scenario import PlannerConfig
from mission_planner.schedule import UavSchedule, model_time_s, planner_of, run_with
from mission_planner.search import SQRT2
from mission_planner.simulate import RunConfig

CHANGES = (PlannerChange(t_s=10.0, w=0.2), PlannerChange(t_s=0.0, w=0.8),
           PlannerChange(t_s=5.0, uav=2, criterion="distance"))


def test_take_off_adopts_only_changes_at_zero() -> None:
    s = UavSchedule(1, PlannerConfig(w=1.0), CHANGES)
    assert s.reach(0.0, (0, 0), take_off=True) and s.config.w == 0.8 and s.pending == 1


def test_change_waits_for_the_first_centre_at_or_after_t_s() -> None:
    s = UavSchedule(1, PlannerConfig(w=1.0), CHANGES)
    s.reach(0.0, (0, 0), take_off=True)
    assert not s.reach(9.5, (1, 0))
    assert s.reach(10.0, (2, 0)) and s.config.w == 0.2


def test_change_for_another_uav_is_not_adopted() -> None:
    s = UavSchedule(1, PlannerConfig(w=1.0), CHANGES)
    s.reach(0.0, (0, 0), take_off=True)
    s.reach(20.0, (3, 0))
    assert s.config.criterion == "risk" and s.pending == 0


def test_records_say_when_where_and_what() -> None:
    s = UavSchedule(2, PlannerConfig(w=1.0), CHANGES)
    s.reach(0.0, (0, 0), take_off=True)
    s.reach(12.5, (4, 1))
    assert [(r.t_s, r.applied_s, r.cell, r.effect) for r in s.records] == [
        (0.0, 0.0, (0, 0), "w 1 -> 0.8"),
        (5.0, 12.5, (4, 1), "criterion risk -> distance"),
        (10.0, 12.5, (4, 1), "w 0.8 -> 0.2")]


def test_change_to_the_settings_in_force_triggers_no_replan() -> None:
    s = UavSchedule(1, PlannerConfig(w=0.5), (PlannerChange(t_s=1.0, w=0.5),))
    assert not s.reach(1.0, (1, 1)) and s.records[0].effect == "no change"


def test_use_the_bound_without_a_bound_fails_naming_the_change() -> None:
    s = UavSchedule(1, PlannerConfig(w=0.5), (PlannerChange(t_s=3.0, w=-1),))
    with pytest.raises(InputError, match=r"^planner.change at t_s = 3 for UAV 1: w: "):
        s.reach(4.0, (1, 1))


def test_model_time_sums_edges_at_speed() -> None:
    assert model_time_s([(0, 0), (1, 0), (2, 1)], 10.0, 5.0) == pytest.approx(2 + 2 * SQRT2)


def test_run_config_round_trips_through_planner_settings() -> None:
    run = RunConfig(PlannerConfig(bound=1.3, w_step=0.05, criterion="distance", psi=2.0,
                                  cost="survival", search="sweep"), lethal=True, seed=4)
    assert run_with(run, planner_of(run)) == run


def test_run_with_fixed_w_clears_the_bound() -> None:
    run = run_with(RunConfig(PlannerConfig(bound=1.3)), PlannerConfig(w=0.3))
    assert (run.planner.w, run.planner.bound, run.label) == (0.3, None, "w=0.3")
