"""Planner changes: validation, the w / bound rule, descriptions, the remaining budget."""

from __future__ import annotations

import pytest

from mission_planner.errors import InputError
from mission_planner.planner_change import (
    PlannerChange,
    PlannerChangeError,
    apply_change,
    describe_change,
    knob_values,
    remaining_budget,
)
from mission_planner.scenario import PlannerConfig

FIXED = PlannerConfig(w=0.5)
BOUND = PlannerConfig(bound=1.2)


def test_fixed_w_change_sets_w() -> None:
    assert apply_change(FIXED, PlannerChange(w=0.2)).w == 0.2


def test_fixed_w_change_leaves_bound_mode() -> None:
    after = apply_change(BOUND, PlannerChange(w=0.0))
    assert (after.mode, after.fixed_w) == ("fixed", 0.0)


def test_bound_change_selects_bound_mode() -> None:
    after = apply_change(FIXED, PlannerChange(bound=1.3))
    assert (after.mode, after.bound) == ("bound", 1.3)


def test_w_minus_one_uses_bound_in_force() -> None:
    cfg = PlannerConfig(w=0.3, bound=1.4)
    assert apply_change(cfg, PlannerChange(w=-1)) == PlannerConfig(w=None, bound=1.4)


def test_w_minus_one_with_bound_sets_both() -> None:
    after = apply_change(FIXED, PlannerChange(w=-1, bound=1.5))
    assert (after.mode, after.bound, after.w) == ("bound", 1.5, None)


def test_w_minus_one_without_any_bound_is_refused() -> None:
    with pytest.raises(PlannerChangeError, match="^w: -1"):
        apply_change(FIXED, PlannerChange(w=-1))


def test_bound_zero_returns_to_fixed_w_in_force() -> None:
    after = apply_change(PlannerConfig(w=0.4, bound=1.2), PlannerChange(bound=0))
    assert (after.mode, after.fixed_w) == ("fixed", 0.4)


def test_other_fields_change_alone() -> None:
    after = apply_change(BOUND, PlannerChange(criterion="distance", cost="survival",
                                              w_step=0.05, psi=2.0))
    assert after == PlannerConfig(bound=1.2, criterion="distance", cost="survival",
                                  w_step=0.05, psi=2.0)


def test_psi_zero_means_auto() -> None:
    assert apply_change(PlannerConfig(psi=3.0), PlannerChange(psi=0)).psi is None


def test_apply_does_not_touch_the_original() -> None:
    apply_change(FIXED, PlannerChange(w=0.1))
    assert FIXED.w == 0.5


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"w": 1.5}, "w"), ({"w": -0.5}, "w"), ({"w": float("nan")}, "w"), ({"w": "x"}, "w"),
    ({"bound": 0.5}, "bound"), ({"bound": -1.0}, "bound"), ({"w": 0.2, "bound": 1.2}, "bound"),
    ({"criterion": "fast"}, "criterion"), ({"cost": "square"}, "cost"),
    ({"psi": -1.0}, "psi"), ({"w_step": 0.0}, "w_step"), ({"w_step": 2.0}, "w_step"),
    ({"t_s": -1.0, "w": 0.0}, "t_s"), ({"uav": 0, "w": 0.0}, "uav"),
    ({"uav": True, "w": 0.0}, "uav"), ({"t_s": 3.0}, "change"),
])
def test_bad_change_names_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(PlannerChangeError) as info:
        PlannerChange(**kwargs)  # type: ignore[arg-type]
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: ")


def test_change_error_is_an_input_error() -> None:
    assert issubclass(PlannerChangeError, InputError)


def test_applies_to_whole_fleet_or_one_uav() -> None:
    assert [PlannerChange(w=0).applies_to(3), PlannerChange(w=0, uav=2).applies_to(3),
            PlannerChange(w=0, uav=3).applies_to(3)] == [True, False, True]


@pytest.mark.parametrize(("before", "change", "text"), [
    (FIXED, PlannerChange(w=0.2), "w 0.5 -> 0.2"),
    (PlannerConfig(), PlannerChange(w=0.0), "w 1 -> 0"),
    (FIXED, PlannerChange(bound=1.3), "w 0.5 -> bound 1.3"),
    (BOUND, PlannerChange(bound=1.5, criterion="distance"),
     "bound 1.2 -> 1.5, criterion risk -> distance"),
    (BOUND, PlannerChange(psi=2.5), "psi auto -> 2.5"),
    (FIXED, PlannerChange(w=0.5), "no change"),
])
def test_describe_change(before: PlannerConfig, change: PlannerChange, text: str) -> None:
    assert describe_change(before, apply_change(before, change)) == text


def test_knob_values_in_each_mode() -> None:
    assert (knob_values(FIXED), knob_values(BOUND)) == (
        {"w": 0.5, "bound": 0.0, "psi": 0.0}, {"w": -1.0, "bound": 1.2, "psi": 0.0})


def test_remaining_budget_counts_flown_length_against_new_bound() -> None:
    # 10 cells trip, 4 flown: under a new bound 1.5 there are 15 - 4 = 11 left
    assert remaining_budget(1.5, 10.0, 4.0) == pytest.approx(11.0)


def test_remaining_budget_is_none_without_bound() -> None:
    assert remaining_budget(None, 10.0, 4.0) is None
