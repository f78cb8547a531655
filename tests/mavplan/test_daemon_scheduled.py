"""An agent's schedule follower: the simulation's rule, applied to a replanner."""

from __future__ import annotations

from dataclasses import replace

from mavplan.daemon.scheduled import ScheduleFollower
from mission_planner.planner_change import PlannerChange
from mission_planner.scenario import PlannerConfig, load_scenario
from mission_planner.simulate import RunConfig, simulate


class FakeReplanner:
    def __init__(self, config: RunConfig) -> None:
        self.config = config
        self.history: list[RunConfig] = []

    def reconfigure(self, config: RunConfig) -> None:
        self.history.append(config)
        self.config = config


SCHEDULE = (PlannerChange(t_s=0.0, criterion="distance"), PlannerChange(t_s=6.0, w=0.0))


def test_take_off_applies_changes_at_zero_only() -> None:
    sc = replace(load_scenario("small"), schedule=SCHEDULE)
    rp = FakeReplanner(RunConfig(PlannerConfig(w=1.0)))
    assert ScheduleFollower(sc, sc.fleet.uavs[0]).at_take_off(rp)
    assert (rp.config.planner.criterion, rp.config.planner.w) == ("distance", 1.0)


def test_adopts_at_the_same_cell_as_simulate() -> None:
    sc = replace(load_scenario("small"), schedule=SCHEDULE)
    sim = simulate(sc, RunConfig(PlannerConfig(w=1.0)))
    for u in sim.uavs:
        rp = FakeReplanner(RunConfig(PlannerConfig(w=1.0)))
        f = ScheduleFollower(sc, sc.uav(u.id))
        f.at_take_off(rp)
        hits = [(k, t) for k in range(1, len(u.path) + 1)
                if (t := f.at_centre(rp, u.path[:k])) is not None]
        want = next(c for c in sim.changes if c.uav == u.id and c.t_s == 6.0)
        assert hits == [(u.path.index(want.cell) + 1, "change: w 1 -> 0")]
        assert f.records[-1] == want and rp.config.planner.w == 0.0


def test_keeps_a_change_made_meanwhile() -> None:
    sc = replace(load_scenario("small"), schedule=(PlannerChange(t_s=1.0, w_step=0.05),))
    rp = FakeReplanner(RunConfig(PlannerConfig(w=1.0)))
    f = ScheduleFollower(sc, sc.fleet.uavs[0])
    rp.config = RunConfig(PlannerConfig(bound=1.4))                 # e.g. from a ground station
    u = sc.fleet.uavs[0]
    assert f.at_centre(rp, [u.start, (u.start[0] + 1, u.start[1])]) is not None
    assert (rp.config.planner.bound, rp.config.planner.w_step) == (1.4, 0.05)


def test_nothing_at_the_goal() -> None:
    sc = replace(load_scenario("small"), schedule=(PlannerChange(t_s=0.5, w=0.0),))
    u = sc.fleet.uavs[0]
    rp = FakeReplanner(RunConfig(PlannerConfig(w=1.0)))
    assert ScheduleFollower(sc, u).at_centre(rp, [u.start, u.goal]) is None
    assert rp.history == []


def test_change_that_cannot_apply_is_logged_and_skipped() -> None:
    sc = replace(load_scenario("small"), schedule=(PlannerChange(t_s=1.0, w=-1),))
    u = sc.fleet.uavs[0]
    rp = FakeReplanner(RunConfig(PlannerConfig(w=0.5)))   # no bound to use (a GCS dropped it)
    f = ScheduleFollower(sc, u)
    assert f.at_centre(rp, [u.start, (u.start[0] + 1, u.start[1])]) is None
    assert rp.config == RunConfig(PlannerConfig(w=0.5)) and rp.history == []
