"""The plan tracker: where a vehicle is along its plan, without sockets."""

from __future__ import annotations

import math

import pytest

from mavplan.daemon.tracker import PlanTracker, TimeRate, nearest_edge, waypoint_ahead

PLAN = [(0, 0), (1, 0), (2, 0), (3, 1), (4, 1)]


def _tracker() -> PlanTracker:
    t = PlanTracker((0, 0), (6, 4))
    t.replace([], list(PLAN))
    return t


def test_advance_counts_the_cells_flown_and_drops_them() -> None:
    t = _tracker()
    t.advance_to((3, 1))
    assert t.plan == [(3, 1), (4, 1)]
    assert t.flown == pytest.approx(2 + math.sqrt(2))


def test_advance_to_a_passed_cell_is_ignored() -> None:
    t = _tracker()
    t.advance_to((2, 0))
    t.advance_to((1, 0))
    assert t.plan[0] == (2, 0) and t.flown == pytest.approx(2.0)


def test_advance_off_the_plan_counts_the_straight_step() -> None:
    t = _tracker()
    t.advance_to((0, 2))
    assert t.plan == [(0, 2)] and t.flown == pytest.approx(2.0)


def test_between_fills_from_the_plan() -> None:
    assert _tracker().between((0, 0), (3, 1)) == [(1, 0), (2, 0)]


def test_between_off_the_plan_is_a_straight_line() -> None:
    assert _tracker().between((0, 3), (3, 3)) == [(1, 3), (2, 3)]


def test_lockstep_origin_between_centres_is_the_next_cell() -> None:
    t = _tracker()
    o = t.origin_at_step((1, 0), (2, 0))
    assert o.cell == (2, 0) and o.head == [(1, 0)] and o.flown == pytest.approx(2.0)


def test_lockstep_origin_at_a_centre_is_that_cell() -> None:
    o = _tracker().origin_at_step((2, 0), None)
    assert o.cell == (2, 0) and o.head == [] and o.flown == pytest.approx(2.0)


def test_realtime_origin_is_ahead_of_the_vehicle() -> None:
    t = _tracker()
    o = t.origin_at((1.9, 0.5), flying=True, lead_cells=0.0)   # just before (2, 0)
    assert t.plan[0] == (1, 0)
    assert o.cell == (2, 0) and o.head == [(1, 0)] and o.flown == pytest.approx(2.0)


def test_realtime_origin_moves_further_with_a_long_replan() -> None:
    o = _tracker().origin_at((1.9, 0.5), flying=True, lead_cells=1.5)
    assert o.cell == (3, 1) and o.head == [(1, 0), (2, 0)]


def test_realtime_origin_on_the_ground_is_the_start() -> None:
    o = _tracker().origin_at((0.5, 0.5), flying=False, lead_cells=3.0)
    assert o.cell == (0, 0) and o.head == [] and o.flown == 0.0


def test_realtime_origin_off_the_plan_is_the_cell_below() -> None:
    t = _tracker()
    o = t.origin_at((0.4, 3.6), flying=True, lead_cells=0.0)
    assert o.cell == (0, 3) and t.plan == [(0, 3)]


def test_waypoint_ahead_skips_waypoints_behind_the_vehicle() -> None:
    wps = [(0, 0), (2, 0), (4, 1)]
    assert waypoint_ahead(PLAN, wps, (2.2, 0.6)) == 1   # before (2, 0)
    assert waypoint_ahead(PLAN, wps, (2.8, 0.8)) == 2   # past it
    assert waypoint_ahead(PLAN, wps, (0.7, 0.5)) == 1
    assert waypoint_ahead(PLAN, wps, None) == 0
    assert waypoint_ahead(PLAN, wps, (2.0, 2.0)) == 1   # off the path: the nearest one


def test_nearest_edge_of_a_single_cell_is_none() -> None:
    assert nearest_edge([(1, 1)], (1.5, 1.5)) == (None, math.inf)


def test_resume_keeps_the_plan_after_the_last_visit() -> None:
    t = PlanTracker((0, 0), (6, 4))
    t.resume([(0, 0), (1, 0), (2, 0)], list(PLAN), 0.0)
    assert t.plan == [(2, 0), (3, 1), (4, 1)] and t.flown == pytest.approx(2.0)
    t.advance_to((1, 0))            # a late report of a passed cell does not move back
    assert t.plan[0] == (2, 0)


def test_time_rate_from_samples() -> None:
    r = TimeRate()
    assert r.rate == 1.0
    for k in range(11):
        r.add(k * 0.1, k * 2.0)
    assert r.rate == pytest.approx(20.0)


def test_adopt_mission_follows_what_the_vehicle_flies_not_the_logged_plan() -> None:
    # the log holds PLAN, but the vehicle took another mission from (2, 0) on
    t = PlanTracker((0, 0), (6, 4))
    t.resume([(0, 0), (1, 0)], list(PLAN), 0.0)
    flying = [(2, 0), (3, 0), (4, 0), (5, 1)]
    t.adopt_mission(flying)
    assert t.plan == [(1, 0)] + flying
    o = t.origin_at((3.8, 0.5), flying=True, lead_cells=0.0)   # on the mission, past (3, 0)
    assert o.cell == (4, 0) and o.head == [(3, 0)]


def test_adopt_mission_fills_the_cells_before_its_first_waypoint() -> None:
    t = PlanTracker((0, 0), (6, 4))
    t.resume([(0, 0)], list(PLAN), 0.0)
    t.adopt_mission([(2, 0), (3, 1)])   # uploaded with the origin two cells ahead
    assert t.plan == [(0, 0), (1, 0), (2, 0), (3, 1)]
