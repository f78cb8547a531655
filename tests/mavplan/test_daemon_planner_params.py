"""The MP_* parameters of an agent (mavplan.daemon.planner_params)."""

from __future__ import annotations

import pytest

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.params import INT32, REAL32, decode_value
from mavplan.daemon.planner_params import PlannerParams, values_of
from mission_planner.scenario import PlannerConfig


def _set(name: str, value: float, ptype: int = REAL32):
    return mavlink.MAVLink(None, 245, 190).param_set_encode(3, 191, name.encode(), value, ptype)


def _sent(out) -> dict[str, float]:
    return {v.param_id: decode_value(v.param_value, v.param_type) for v in out.values}


def test_values_read_off_the_settings_in_force():
    assert values_of(PlannerConfig(w=0.5)) == {"MP_W": 0.5, "MP_BOUND": 0.0, "MP_CRIT": 0.0,
                                               "MP_PSI": 0.0, "MP_WSTEP": 0.1, "MP_COST": 0.0}
    v = values_of(PlannerConfig(bound=1.3, criterion="distance", cost="survival", psi=2.0))
    assert (v["MP_W"], v["MP_BOUND"], v["MP_CRIT"], v["MP_COST"], v["MP_PSI"]) == (
        -1.0, 1.3, 1.0, 1.0, 2.0)


def test_set_w_gives_the_change_and_the_new_settings():
    pp = PlannerParams(PlannerConfig(w=0.5))
    out = pp.handle(_set("MP_W", 0.2))
    assert out.change is not None and out.change.w == 0.2
    assert out.before == PlannerConfig(w=0.5) and out.after == PlannerConfig(w=0.2)
    assert pp.config == PlannerConfig(w=0.2) and out.fleet


def test_set_bound_switches_to_bound_mode_and_reports_mp_w_moved():
    pp = PlannerParams(PlannerConfig(w=0.5))
    out = pp.handle(_set("MP_BOUND", 1.25))
    assert pp.config.bound == 1.25 and pp.config.mode == "bound"
    assert _sent(out) == {"MP_BOUND": 1.25, "MP_W": -1.0}


def test_w_minus_one_without_a_bound_is_rejected_with_the_value_in_force():
    pp = PlannerParams(PlannerConfig(w=0.5))
    out = pp.handle(_set("MP_W", -1.0))
    assert out.change is None and "bound" in out.rejected
    assert _sent(out) == {"MP_W": 0.5} and pp.config == PlannerConfig(w=0.5)


def test_enum_parameter_sets_the_criterion():
    pp = PlannerParams(PlannerConfig(bound=1.2))
    out = pp.handle(_set("MP_CRIT", 1.0, INT32))
    assert out.after is not None and out.after.criterion == "distance"


def test_scope_is_local_and_makes_no_planner_change():
    pp = PlannerParams(PlannerConfig(w=0.5))
    out = pp.handle(_set("MP_SCOPE", 0.0, INT32))
    assert out.change is None and pp.scope == 0
    assert not pp.handle(_set("MP_W", 0.1)).fleet


@pytest.mark.parametrize("name,value,ptype", [("MP_W", 1.5, REAL32), ("MP_W", -0.5, REAL32),
                                              ("MP_BOUND", 0.5, REAL32),
                                              ("MP_COST", 2.0, INT32),
                                              ("MP_WSTEP", 0.0, REAL32)])
def test_out_of_range_changes_nothing(name, value, ptype):
    pp = PlannerParams(PlannerConfig(w=0.5))
    out = pp.handle(_set(name, value, ptype))
    assert out.change is None and pp.config == PlannerConfig(w=0.5) and out.rejected


def test_adopt_reports_only_what_moved():
    pp = PlannerParams(PlannerConfig(w=0.5))
    moved = pp.adopt(PlannerConfig(w=0.5, cost="survival"))
    assert [v.param_id for v in moved] == ["MP_COST"]
