"""The agent's knowledge: belief, observations, visits and the state log, without sockets."""

from __future__ import annotations

from pathlib import Path

from mavlink_bridge.observations import Observation
from mavplan.daemon.knowledge import Knowledge
from mavplan.daemon.tracker import PlanTracker
from mission_planner.metrics import Flight, Visit
from mission_planner.scenario import Cell, load_scenario

SC = load_scenario("small")
PLAN: list[Cell] = [(0, 2), (1, 2), (2, 2), (3, 2), (4, 2)]


def block(centre: Cell, occupied: Cell | None = None) -> tuple[tuple[Cell, bool], ...]:
    x0, y0 = centre
    return tuple(((x, y), (x, y) == occupied) for x in range(x0 - 1, x0 + 2)
                 for y in range(y0 - 1, y0 + 2))


def knowledge(state: Path | None = None) -> Knowledge:
    tracker = PlanTracker(PLAN[0], (SC.grid.nx, SC.grid.ny))
    tracker.replace([], list(PLAN))
    return Knowledge(SC, 1, Flight(1), tracker, state)


def test_learn_marks_a_belief_change_once() -> None:
    kn = knowledge()
    first = Observation(2, 0, 1000, block((5, 5), occupied=(5, 5)))
    assert kn.learn(first, "shared") is first
    assert kn.dirty and kn.dirty_trigger == "shared obs 2:0"
    kn.dirty = False
    assert kn.learn(first, "shared") is None          # held already
    assert not kn.dirty


def test_own_report_fills_skipped_cells_from_the_plan() -> None:
    kn = knowledge()
    kn.own_report(Observation(1, 0, 0, block((1, 2))))
    kn.own_report(Observation(1, 1, 3000, block((4, 2))))   # (2, 2), (3, 2) unreported
    assert [v.cell for v in kn.flight.visits] == [(1, 2), (2, 2), (3, 2), (4, 2)]
    assert kn.flight.visits[1].sensed == () and kn.flight.visits[3].time_s == 3.0
    assert kn.tracker.plan == [(4, 2)]


def test_fill_to_goal_adds_the_rest_of_the_plan() -> None:
    kn = knowledge()
    kn.own_report(Observation(1, 0, 1000, block((1, 2))))
    assert kn.fill_to((4, 2)) == 3
    assert [v.cell for v in kn.flight.visits][-3:] == [(2, 2), (3, 2), (4, 2)]


def test_retime_visit_only_touches_the_last_visit_at_that_cell() -> None:
    kn = knowledge()
    kn.own_report(Observation(1, 0, 1000, block((1, 2))))
    kn.retime_visit((2, 2), 9.0)
    assert kn.flight.visits[-1].time_s == 1.0
    kn.retime_visit((1, 2), 1.234)
    assert kn.flight.visits[-1] == Visit(1.234, (1, 2), block((1, 2)))


def test_state_log_brings_back_belief_visits_and_plan(tmp_path: Path) -> None:
    path = tmp_path / "uav1.jsonl"
    kn = knowledge(path)
    kn.own_report(Observation(1, 0, 1000, block((1, 2), occupied=(2, 3))))
    kn.learn(Observation(3, 0, 2000, block((8, 6), occupied=(8, 6))), "shared")
    kn.record_plan()
    kn.close()
    again = knowledge(path)
    again.close()
    assert again.resumed and again.store.total == 2
    assert again.belief_state() == kn.belief_state()
    assert [v.cell for v in again.flight.visits] == [(1, 2)]
    assert again.tracker.plan == kn.tracker.plan and again.first_seq == 1
