"""simulate.py's pieces checked one by one, for what the whole runs do not pin: the plans of
several planners in one instant, the search made ahead on its worker thread, the lethal draw.

The fake planners below answer with tagged values and record the calls they get, so that
the expected results are written out here, not computed by the code under test.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from mission_planner.habitat import Belief
from mission_planner.scenario import Cell, Scenario, UavSpec, load_scenario
from mission_planner.simulate import _Ahead, _plan_pairs, _Uav
from mission_planner.sweep import PlanRequest

DEADLINE_S = 30.0  # generous: a loaded machine may be slow to schedule the worker


@pytest.fixture(scope="module")
def small() -> Scenario:
    return load_scenario("small")


@dataclass
class _Tagger:
    """Answers request r with (name, r) and records every call's requests and thread."""

    name: str
    calls: list[list[PlanRequest]] = field(default_factory=list)
    threads: list[str] = field(default_factory=list)
    hold: threading.Event | None = None  # when set: wait for it before answering
    started: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    linger_s: float = 0.0  # after the hold: keeps the worker busy this long

    def plan(self, danger: Any, requests: list[PlanRequest]) -> list[tuple[str, PlanRequest]]:
        self.threads.append(threading.current_thread().name)
        self.calls.append(list(requests))
        self.started.set()
        if self.hold is not None:
            assert self.hold.wait(DEADLINE_S)
        if self.linger_s:
            threading.Event().wait(self.linger_s)
        self.done.set()
        return [(self.name, r) for r in requests]


def _req(x: int) -> PlanRequest:
    return PlanRequest((x, 0), (9, 9))


def test_plan_pairs_asks_each_planner_once_for_its_requests_in_order() -> None:
    a, b = _Tagger("a"), _Tagger("b")
    r = [_req(i) for i in range(5)]
    pairs = [(a, r[0]), (b, r[1]), (a, r[2]), (a, r[3]), (b, r[4])]
    got = _plan_pairs(np.zeros((3, 3)), pairs)  # type: ignore[arg-type]
    assert got == [("a", r[0]), ("b", r[1]), ("a", r[2]), ("a", r[3]), ("b", r[4])]
    assert a.calls == [[r[0], r[2], r[3]]]
    assert b.calls == [[r[1], r[4]]]


def test_plan_pairs_of_one_planner_is_one_call() -> None:
    a = _Tagger("a")
    r = [_req(i) for i in range(3)]
    assert _plan_pairs(np.zeros((3, 3)), [(a, q) for q in r]) == [  # type: ignore[misc]
        ("a", q) for q in r]
    assert a.calls == [r]


def _start(ahead: _Ahead, belief: Belief, pairs: list[tuple[Any, PlanRequest]],
           at: float | None = None) -> None:
    ahead.start(belief.copy(), (belief.n_observed, belief.n_occupied), [], pairs, at=at)


def test_nothing_is_handed_over_before_a_search_is_started(small: Scenario) -> None:
    ahead = _Ahead()
    belief = Belief.from_scenario(small)
    assert ahead.used == 0
    assert ahead.take(belief, []) is None
    assert ahead.take(belief, [(_Tagger("a"), _req(0))]) is None  # type: ignore[list-item]
    assert ahead.used == 0
    ahead.close()


def test_the_search_made_ahead_is_handed_over_once(small: Scenario) -> None:
    belief = Belief.from_scenario(small)
    a = _Tagger("a")
    pairs = [(a, _req(1)), (a, _req(2))]
    ahead = _Ahead()
    try:
        _start(ahead, belief, pairs)
        assert ahead.take(belief, pairs) == [("a", _req(1)), ("a", _req(2))]
        assert ahead.used == 1
        assert ahead.take(belief, pairs) is None  # taken already
        assert ahead.used == 1
        _start(ahead, belief, pairs)
        assert ahead.take(belief, pairs) is not None
        assert ahead.used == 2
    finally:
        ahead.close()


def test_another_search_or_belief_gets_nothing(small: Scenario) -> None:
    belief = Belief.from_scenario(small)
    a, b = _Tagger("a"), _Tagger("b")
    ahead = _Ahead()
    try:
        _start(ahead, belief, [(a, _req(1))])
        assert ahead.take(belief, [(a, _req(2))]) is None  # another request
        _start(ahead, belief, [(a, _req(1))])
        assert ahead.take(belief, [(b, _req(1))]) is None  # another planner
        _start(ahead, belief, [(a, _req(1))])
        other = belief.copy()
        assert other.observe([((0, 0), False)])
        assert ahead.take(other, [(a, _req(1))]) is None  # another belief
        assert other.danger()[0, 0] != belief.danger()[0, 0]  # so another danger map
        assert ahead.used == 0
    finally:
        ahead.close()


def test_a_search_for_a_later_instant_is_kept_until_then(small: Scenario) -> None:
    """Searched two instants ahead, it is not offered to the instant in between (which is
    searched on its own meanwhile) and is handed over at its own instant; one whose
    instant went by is dropped."""
    belief = Belief.from_scenario(small)
    a = _Tagger("a")
    ahead = _Ahead()
    try:
        _start(ahead, belief, [(a, _req(1))], at=5.0)
        assert ahead.take(belief, [(a, _req(0))], now=2.5) is None
        assert not ahead.idle   # still held
        assert ahead.take(belief, [(a, _req(1))], now=5.0) == [("a", _req(1))]
        assert ahead.idle and ahead.used == 1
        _start(ahead, belief, [(a, _req(1))], at=5.0)
        assert ahead.take(belief, [(a, _req(2))], now=6.0) is None
        assert ahead.idle and ahead.used == 1
    finally:
        ahead.close()


@dataclass
class _Keeper(_Tagger):
    """A tagger that also keeps the danger maps it was given (the objects themselves)."""

    maps: list[Any] = field(default_factory=list)

    def plan(self, danger: Any, requests: list[PlanRequest]) -> list[tuple[str, PlanRequest]]:
        self.maps.append(danger)
        return super().plan(danger, requests)


FORECAST = [[((3, 3), True), ((4, 3), False)]]


def _search_on_forecast(ahead: _Ahead, belief: Belief, k: _Keeper) -> Belief:
    """Start k's search ahead on `belief` plus FORECAST; the forecast belief."""
    seen = belief.copy()
    seen.observe(FORECAST[0])
    pairs: list[Any] = [(k, _req(1))]
    ahead.start(seen, (belief.n_observed, belief.n_occupied), FORECAST, pairs)
    return seen


def test_the_search_is_made_on_the_forecast_belief(small: Scenario) -> None:
    """The worker's danger map is the run's belief plus the forecast observations."""
    belief = Belief.from_scenario(small)
    k = _Keeper("k")
    ahead = _Ahead()
    try:
        seen = _search_on_forecast(ahead, belief, k)
        assert ahead.take(seen, [(k, _req(1))]) == [("k", _req(1))]
    finally:
        ahead.close()
    np.testing.assert_array_equal(k.maps[0], seen.danger())
    assert not np.array_equal(k.maps[0], belief.danger())


def test_the_instant_taking_a_search_takes_its_danger_map_too(small: Scenario) -> None:
    """The run's belief, equal to the forecast one but another object, is handed the map
    the search was made on instead of computing its own."""
    belief = Belief.from_scenario(small)
    k = _Keeper("k")
    ahead = _Ahead()
    try:
        seen = _search_on_forecast(ahead, belief, k)
        belief.observe(FORECAST[0])  # it comes true
        assert belief is not seen
        assert ahead.take(belief, [(k, _req(1))]) == [("k", _req(1))]
    finally:
        ahead.close()
    assert belief.danger() is k.maps[0]


def test_searches_ahead_run_one_at_a_time_on_their_own_thread(small: Scenario) -> None:
    """One worker thread: a second search waits for the first (they share the worker's
    belief), so both run on the same, named thread."""
    belief = Belief.from_scenario(small)
    release = threading.Event()
    first, second = _Tagger("first", hold=release), _Tagger("second")
    ahead = _Ahead()
    try:
        _start(ahead, belief, [(first, _req(1))])
        assert first.started.wait(DEADLINE_S)
        _start(ahead, belief, [(second, _req(2))])  # submitted while the first is busy
        release.set()
        assert ahead.take(belief, [(second, _req(2))]) == [("second", _req(2))]
    finally:
        release.set()
        ahead.close()
    assert first.threads == second.threads
    assert first.threads[0].startswith("simulate-ahead")


def test_closing_waits_for_the_search_in_progress(small: Scenario) -> None:
    belief = Belief.from_scenario(small)
    release = threading.Event()
    busy = _Tagger("busy", hold=release, linger_s=0.3)
    ahead = _Ahead()
    _start(ahead, belief, [(busy, _req(1))])
    assert busy.started.wait(DEADLINE_S)
    release.set()
    ahead.close()
    assert busy.done.is_set()
    assert not any(t.name.startswith("simulate-ahead") for t in threading.enumerate())


class _Draw:
    """An rng whose next draw is a given number."""

    def __init__(self, value: float) -> None:
        self.value = value

    def random(self) -> float:
        return self.value


def test_a_draw_below_the_cell_danger_shoots_the_uav_down(small: Scenario) -> None:
    """Shot down when the draw u < P_s (the SITL's rule, sitl/sensors.py): a draw equal to
    P_s survives, one just below it does not."""
    spec: UavSpec = small.fleet.uavs[0]
    p = np.zeros((small.grid.ny, small.grid.nx))
    p[3, 2] = 0.5  # indexed [y, x]: the cell (2, 3)
    alive = _Uav(spec=spec, plan=[(2, 3)], l_min=1.0)
    assert not alive.shot_down(_Draw(0.5), p, 1.0)  # type: ignore[arg-type]
    assert not alive.lost and alive.sensed == []
    hit = _Uav(spec=spec, plan=[(2, 3)], l_min=1.0)
    assert hit.shot_down(_Draw(np.nextafter(0.5, 0.0)), p, 1.0)  # type: ignore[arg-type]
    assert hit.lost and hit.sensed == [()]


def test_closing_drops_a_search_not_yet_begun(small: Scenario) -> None:
    """A search queued behind the one in progress is cancelled by `close`, not made."""
    belief = Belief.from_scenario(small)
    release = threading.Event()
    first, queued = _Tagger("first", hold=release), _Tagger("queued")
    ahead = _Ahead()
    _start(ahead, belief, [(first, _req(1))])
    assert first.started.wait(DEADLINE_S)
    _start(ahead, belief, [(queued, _req(2))])
    job = ahead._job
    assert job is not None
    closer = threading.Thread(target=ahead.close)
    closer.start()
    try:
        for _ in range(500):  # the cancel comes first in close, before its wait
            if job.cancelled():
                break
            threading.Event().wait(0.01)
    finally:
        release.set()
        closer.join(DEADLINE_S)
    assert job.cancelled()
    assert queued.calls == []


def _counts(b: Belief) -> tuple[int, int]:
    return b.n_observed, b.n_occupied


def _forecast(ahead: _Ahead, belief: Belief, blocks: list[list[tuple[Cell, bool]]],
              pairs: list[Any]) -> Belief:
    """Start a search ahead on `belief` plus the forecast `blocks`; the forecast belief."""
    seen = belief.copy()
    seen.observe(blocks[0])
    ahead.start(seen, _counts(belief), blocks, pairs)
    return seen


def test_a_forecast_that_did_not_come_true_is_not_kept(small: Scenario) -> None:
    """The worker's belief held a forecast cell the run never observed: the next search
    starts again from the run's copy, so its danger map is the run's and is handed over."""
    belief = Belief.from_scenario(small)
    a = _Tagger("a")
    ahead = _Ahead()
    try:
        f1 = [[((3, 3), True), ((3, 4), False)]]
        seen = _forecast(ahead, belief, f1, [(a, _req(1))])
        assert ahead.take(seen, [(a, _req(1))]) == [("a", _req(1))]
        actual = [((6, 6), False), ((6, 7), False)]  # the UAV went elsewhere
        belief.observe(actual)
        ahead.record(actual)
        f2 = [[((8, 8), True)]]
        seen = _forecast(ahead, belief, f2, [(a, _req(2))])
        assert ahead.take(seen, [(a, _req(2))]) == [("a", _req(2))]
        assert ahead.used == 2
    finally:
        ahead.close()


def test_a_forecast_that_came_true_keeps_the_worker_belief(small: Scenario) -> None:
    belief = Belief.from_scenario(small)
    a = _Tagger("a")
    ahead = _Ahead()
    try:
        f1 = [[((3, 3), True), ((3, 4), False)]]
        seen = _forecast(ahead, belief, f1, [(a, _req(1))])
        assert ahead.take(seen, [(a, _req(1))]) is not None
        belief.observe(f1[0])  # it came true
        ahead.record(f1[0])
        f2 = [[((8, 8), True)]]
        seen = _forecast(ahead, belief, f2, [(a, _req(2))])
        assert ahead.take(seen, [(a, _req(2))]) == [("a", _req(2))]
    finally:
        ahead.close()


def test_a_planner_that_answers_too_few_requests_is_an_error() -> None:
    """No UAV is silently left without a plan: the answers must match the requests."""

    class _Short(_Tagger):
        def plan(self, danger: Any, requests: list[PlanRequest]) -> list[tuple[str, PlanRequest]]:
            return super().plan(danger, requests)[:-1]

    short = _Short("s")
    with pytest.raises(ValueError, match="zip"):
        _plan_pairs(np.zeros((3, 3)), [(short, _req(1)), (short, _req(2))])  # type: ignore[list-item]


def _desynchronised() -> Scenario:
    """18 x 14 cells, random starts (tests/mission_planner/test_simulate_ahead.py's
    habitat 0): arrivals fall apart, and some instants are decided in advance."""
    from mission_planner.generator import GeneratorSpec, generate

    return generate(GeneratorSpec(nx=18, ny=14, n_hostile=10, n_uavs=5, layout="rows",
                                  fleet="random"), 0)


@pytest.mark.parametrize(("lo", "hi", "cores", "used"), [
    (252, 252, 2, True),    # the bounds are inclusive
    (253, 1 << 22, 2, False),  # below the smallest grid worth a thread
    (1, 251, 2, False),     # above the largest
    (1, 1 << 22, 1, False),  # one core: nothing to search on
    (1, 1 << 22, None, False),  # unknown cores: counted as one
])
def test_searching_ahead_by_default_needs_two_cores_and_a_grid_in_range(
        monkeypatch: pytest.MonkeyPatch, lo: int, hi: int, cores: int | None,
        used: bool) -> None:
    import importlib

    from mission_planner.scenario import PlannerConfig

    sim = importlib.import_module("mission_planner.simulate")  # the package exports simulate()

    sc = _desynchronised()
    assert sc.grid.n_cells == 252
    monkeypatch.setattr(sim, "AHEAD_MIN_CELLS", lo)
    monkeypatch.setattr(sim, "AHEAD_MAX_CELLS", hi)
    monkeypatch.setattr(sim.os, "cpu_count", lambda: cores)
    run = sim.simulate(sc, sim.RunConfig(PlannerConfig(w=0.5)))
    assert (run.searched_ahead > 0) is used


@pytest.mark.parametrize(("fp", "fn"), [(0.1, 0.0), (0.0, 0.1)])
def test_noisy_sensors_search_nothing_ahead(fp: float, fn: float) -> None:
    """A forecast reads the truth: with either noise rate it could be wrong, so none is made."""
    import dataclasses

    from mission_planner.scenario import PlannerConfig, SensorConfig
    from mission_planner.simulate import RunConfig, simulate

    sc = _desynchronised()
    cfg = RunConfig(PlannerConfig(w=0.5))
    assert simulate(sc, cfg, ahead=True).searched_ahead > 0
    noisy = dataclasses.replace(sc, sensor=SensorConfig(false_positive=fp, false_negative=fn))
    assert simulate(noisy, cfg, ahead=True).searched_ahead == 0


def test_a_run_reports_the_wall_time_it_took(tmp_path: Any) -> None:
    """`duration_s` is the run's own wall time: positive, and within the caller's."""
    import time

    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate
    from tests.mission_planner.test_model_reference import LINE, _load

    sc = _load(tmp_path, LINE, "line")
    t0 = time.perf_counter()
    run = simulate(sc, RunConfig(PlannerConfig(w=0.0)))
    elapsed = time.perf_counter() - t0
    assert 0.0 < run.duration_s <= elapsed


def test_schedule_with_comms_is_refused_in_one_line(small: Scenario) -> None:
    from dataclasses import replace

    from mission_planner.errors import ScenarioError
    from mission_planner.planner_change import PlannerChange
    from mission_planner.scenario import CommsConfig, PlannerConfig
    from mission_planner.simulate import RunConfig, simulate

    sc = replace(small, comms=CommsConfig(), schedule=(PlannerChange(t_s=1.0, w=0.0),))
    with pytest.raises(ScenarioError) as err:
        simulate(sc, RunConfig(PlannerConfig(w=0.5)))
    assert str(err.value) == (f"{small.source}: planner.change: not supported with [comms] "
                              "yet (docs/scenario.md)")


def test_a_run_with_comms_reports_progress_and_stops_at_max_events(tmp_path: Any) -> None:
    """`simulate` hands a [comms] run over with its progress callback and event limit: the
    line scenario's one UAV reaches a centre every 5 s (50 m cells, 10 m/s), as without."""
    from dataclasses import replace

    from mission_planner.scenario import CommsConfig, PlannerConfig
    from mission_planner.simulate import RunConfig, simulate
    from tests.mission_planner.test_model_reference import LINE, _load

    sc = replace(_load(tmp_path, LINE, "line"), comms=CommsConfig(range_m=400.0))
    cfg = RunConfig(PlannerConfig(w=0.0, psi=0.3))
    seen: list[tuple[float, int, int]] = []
    simulate(sc, cfg, progress=lambda t, done, n: seen.append((t, done, n)))
    assert seen == [(5.0, 0, 1), (10.0, 0, 1), (15.0, 0, 1), (20.0, 1, 1)]
    with pytest.raises(RuntimeError, match=r"^simulation did not finish within 2 cell steps$"):
        simulate(sc, cfg, max_events=2)


def _known(sc: Scenario) -> Scenario:
    """`sc` with every cell in its [intel], as the truth has it: nothing is ever learned."""
    from dataclasses import replace

    from mission_planner.habitat import truth_occupancy
    from mission_planner.scenario import Intel

    occ = truth_occupancy(sc.grid, sc.threat)
    cells = [(x, y) for y in range(sc.grid.ny) for x in range(sc.grid.nx)]
    return replace(sc, intel=Intel(occupied=tuple(c for c in cells if occ[c[1], c[0]]),
                                   empty=tuple(c for c in cells if not occ[c[1], c[0]])))


def test_a_planner_change_alone_replans(small: Scenario) -> None:
    """With the whole map known nothing is learned in flight, so no UAV replans, except
    once at the centre where it adopts a change of its settings."""
    from dataclasses import replace

    from mission_planner.planner_change import PlannerChange
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate

    sc = _known(small)
    cfg = RunConfig(PlannerConfig(w=1.0))
    assert [u.replans for u in simulate(sc, cfg).uavs] == [0] * len(sc.fleet.uavs)
    got = simulate(replace(sc, schedule=(PlannerChange(t_s=6.0, w=0.0),)), cfg)
    changed = {c.uav for c in got.changes}
    assert changed and all(c.applied_s >= 6.0 for c in got.changes)
    assert [u.replans for u in got.uavs] == [int(u.id in changed) for u in got.uavs]


def test_a_change_just_after_take_off_waits_for_the_first_centre(small: Scenario) -> None:
    """At take-off only changes at t_s = 0 apply (not those within the instant tolerance)."""
    from dataclasses import replace

    from mission_planner.planner_change import PlannerChange
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import SAME_INSTANT_S, RunConfig, simulate

    sc = replace(small, schedule=(PlannerChange(t_s=SAME_INSTANT_S / 2, w=0.0),))
    got = simulate(sc, RunConfig(PlannerConfig(w=1.0)))
    assert got.changes and all(c.applied_s > 1.0 for c in got.changes)
    start = {u.id: u.path[0] for u in got.uavs}
    assert all(c.cell != start[c.uav] for c in got.changes)


def test_one_uav_searches_its_next_replan_ahead(tmp_path: Any) -> None:
    """A lone UAV replans at the centre it just reached, so its next instant is only
    predicted (straight on): searched ahead while this replan is made, used when the
    replan keeps that direction, and the run is that of searching each replan when it
    comes."""
    from dataclasses import replace

    from mission_planner.generator import GeneratorSpec, generate
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate
    from tests.mission_planner.test_model_reference import LINE, _load

    sc = generate(GeneratorSpec(nx=18, ny=14, n_hostile=10, n_uavs=5, layout="rows",
                                fleet="random"), 0)
    for one in (_load(tmp_path, LINE, "line"),
                replace(sc, fleet=replace(sc.fleet, uavs=sc.fleet.uavs[:1]))):
        cfg = RunConfig(PlannerConfig(w=0.5))
        run, plain = simulate(one, cfg, ahead=True), simulate(one, cfg, ahead=False)
        assert run.uavs[0].replans > 0
        assert run.searched_ahead > 0
        assert run.to_json() == plain.to_json()
        assert run.visits == plain.visits


def test_a_wrong_prediction_is_searched_but_never_used() -> None:
    """Replans that change the next step leave searches made ahead on the wrong cell: some
    are started and not used, and the flights are still those of searching each replan
    when it comes."""
    from mission_planner.generator import GeneratorSpec, generate
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate

    sc = generate(GeneratorSpec(nx=24, ny=18, n_hostile=30, n_uavs=3, layout="clustered",
                                fleet="converge"), 3)
    cfg = RunConfig(PlannerConfig(w=0.7))
    run, plain = simulate(sc, cfg, ahead=True), simulate(sc, cfg, ahead=False)
    assert 0 < run.searched_ahead < run.ahead_started
    assert run.to_json() == plain.to_json()
    assert run.visits == plain.visits
    assert plain.ahead_started == 0


def test_searches_are_counted_one_per_fixed_w_plan(tmp_path: Any) -> None:
    """The line scenario (test_model_reference.py): its UAV plans before take-off, then
    replans after sensing its start block and at each of the 3 centres before its goal
    (each shows a new column); at a fixed w each plan is one goal-tree search."""
    from mission_planner.scenario import PlannerConfig
    from mission_planner.simulate import RunConfig, simulate
    from tests.mission_planner.test_model_reference import LINE, _load

    run = simulate(_load(tmp_path, LINE, "line"), RunConfig(PlannerConfig(w=0.5)))
    assert [u.replans for u in run.uavs] == [4]
    assert run.searches == 1 + 4
