"""The in-process mission (MODEL.md sections 7-8) on the bundled scenarios."""

from __future__ import annotations

import pytest

from mission_planner.scenario import PlannerConfig, load_scenario
from mission_planner.search import octile
from mission_planner.simulate import RunConfig, RunResult, simulate


@pytest.fixture(scope="module")
def paper_runs() -> dict[float, RunResult]:
    sc = load_scenario("paper")
    return {w: simulate(sc, RunConfig(PlannerConfig(w=w))) for w in (1.0, 0.5, 0.0)}


def test_paper_trend_distance_falls_danger_rises(paper_runs: dict[float, RunResult]) -> None:
    m = {w: r.mean() for w, r in paper_runs.items()}
    assert m[1.0]["distance_cells"] > m[0.5]["distance_cells"] > m[0.0]["distance_cells"]
    assert (m[1.0]["posterior_danger_sum"] < m[0.5]["posterior_danger_sum"]
            < m[0.0]["posterior_danger_sum"])
    assert m[0.0]["time_ratio"] == pytest.approx(1.0)
    assert m[1.0]["time_ratio"] > 1.0


def test_all_arrive_without_lethal_mode(paper_runs: dict[float, RunResult]) -> None:
    for r in paper_runs.values():
        assert all(u.arrived and not u.lost for u in r.uavs)
        sc = load_scenario("paper")
        for u in r.uavs:
            assert u.path[0] == sc.uav(u.id).start and u.path[-1] == sc.uav(u.id).goal


def test_flown_paths_are_8_connected(paper_runs: dict[float, RunResult]) -> None:
    for r in paper_runs.values():
        for u in r.uavs:
            for a, b in zip(u.path, u.path[1:], strict=False):
                assert max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1


def test_uavs_replan_in_flight(paper_runs: dict[float, RunResult]) -> None:
    assert all(u.replans > 0 for u in paper_runs[0.5].uavs)


def test_bound_mode_whole_trip_fits() -> None:
    sc = load_scenario("paper")
    for bound in (1.05, 1.2):
        r = simulate(sc, RunConfig(PlannerConfig(bound=bound)))
        for u in r.uavs:
            lm = octile(sc.uav(u.id).start, sc.uav(u.id).goal)
            assert u.distance_cells <= bound * lm + 1e-6
            assert u.time_ratio <= bound + 1e-9


def test_same_seed_same_output_lethal() -> None:
    sc = load_scenario("paper")
    a = simulate(sc, RunConfig(PlannerConfig(w=0.0), lethal=True, seed=7)).to_json()
    b = simulate(sc, RunConfig(PlannerConfig(w=0.0), lethal=True, seed=7)).to_json()
    assert a == b
    lost = [sum(u["lost"] for u in simulate(
        sc, RunConfig(PlannerConfig(w=0.0), lethal=True, seed=s)).to_json()["uavs"])
        for s in range(4)]
    assert max(lost) > 0   # w = 0 crosses the rows of agents: some UAVs are shot down


def test_metrics_consistent(paper_runs: dict[float, RunResult]) -> None:
    sc = load_scenario("paper")
    for u in paper_runs[1.0].uavs:
        assert u.distance_m == pytest.approx(u.distance_cells * sc.grid.cell_size_m, rel=1e-3)
        assert 0.0 < u.safety_truth <= 1.0 and 0.0 < u.safety_final <= 1.0


def test_small_scenario_deterministic() -> None:
    sc = load_scenario("small")
    cfg = RunConfig.from_scenario(sc)
    assert simulate(sc, cfg).to_json() == simulate(sc, cfg).to_json()


def test_metrics_from_flights_equal_simulation(paper_runs: dict[float, RunResult]) -> None:
    from mission_planner.metrics import Flight, Visit, evaluate

    sc = load_scenario("paper")
    for r in paper_runs.values():
        flights = [Flight(uid, [Visit(t, c, s) for t, c, s in vs],
                          replans=next(u.replans for u in r.uavs if u.id == uid))
                   for uid, vs in r.visits.items()]
        assert [u.to_json() for u in evaluate(sc, flights)] == [u.to_json() for u in r.uavs]


def test_block_centre_at_borders() -> None:
    import numpy as np

    from mission_planner.habitat import sense_block
    from mission_planner.metrics import block_centre

    sc = load_scenario("small")
    truth = np.zeros((sc.grid.ny, sc.grid.nx), dtype=bool)
    for cell in [(0, 0), (15, 11), (0, 5), (7, 11), (7, 6)]:
        assert block_centre([c for c, _ in sense_block(cell, truth)], sc.grid) == cell


def test_sensor_noise_reads_as_the_sitl_sensor() -> None:
    """[sensor] rates apply in process, drawn as a SITL vehicle draws them (run seed and
    system id), so the same cells read the same way in both."""
    import dataclasses

    from mission_planner.scenario import SensorConfig
    from mission_planner.sensing import BlockSensor, noise_rng

    sc = load_scenario("small")
    noisy = dataclasses.replace(sc, sensor=SensorConfig(false_positive=0.2, false_negative=0.3))
    run = simulate(noisy, RunConfig(PlannerConfig(w=0.5), seed=4))
    differs = False
    for i, u in enumerate(noisy.fleet.uavs):
        sitl_like = BlockSensor(noisy, noise_rng(4, i + 1))
        clean = BlockSensor(sc, noise_rng(4, i + 1))
        for _, cell, sensed in run.visits[u.id]:
            assert list(sensed) == sitl_like.read(cell)
            differs |= list(sensed) != clean.read(cell)
    assert differs


def _line(tmp_path):
    from tests.mission_planner.test_model_reference import LINE, _load

    return _load(tmp_path, LINE, "line")


ROW = [(0, 1), (1, 1), (2, 1), (3, 1), (4, 1)]


def test_a_run_reports_its_events_visits_and_progress(tmp_path) -> None:
    """The line scenario (tests/mission_planner/test_model_reference.py): one UAV flies
    the middle row, 50 m cells at 10 m/s, so it reaches a centre every 5 s."""
    sc = _line(tmp_path)
    seen: list[tuple[float, int, int]] = []
    r = simulate(sc, RunConfig(PlannerConfig(w=0.0, psi=0.3), seed=3),
                 progress=lambda t, done, n: seen.append((t, done, n)))
    assert r.initial_paths == {1: ROW}
    assert r.events == 4
    assert r.psi == 0.3
    assert seen == [(5.0, 0, 1), (10.0, 0, 1), (15.0, 0, 1), (20.0, 1, 1)]
    assert [(t, c) for t, c, _ in r.visits[1]] == [(5.0 * k, c) for k, c in enumerate(ROW)]
    # each visit senses the 3 x 3 block under it (clipped at the border); the agent is at (2, 0)
    assert [len(s) for _, _, s in r.visits[1]] == [6, 9, 9, 9, 6]
    assert [sorted(c for c, occ in s if occ) for _, _, s in r.visits[1]] == [
        [], [(2, 0)], [(2, 0)], [(2, 0)], []]
    doc = r.to_json()
    assert {k: doc[k] for k in ("w", "bound", "psi", "criterion", "cost", "search",
                                "searches", "lethal", "seed", "changes")} == {
        "w": 0.0, "bound": None, "psi": 0.3, "criterion": "risk", "cost": "linear",
        "search": "larac", "searches": r.searches, "lethal": False, "seed": 3, "changes": []}
    assert doc["uavs"] == [u.to_json() for u in r.uavs] and doc["mean"] == r.mean()
    assert doc["uavs"][0]["path"] == [list(c) for c in ROW]


def test_a_run_that_does_not_end_is_stopped(tmp_path) -> None:
    with pytest.raises(RuntimeError, match=r"^simulation did not finish within 2 cell steps$"):
        simulate(_line(tmp_path), RunConfig(PlannerConfig(w=0.0)), max_events=2)


def test_run_labels() -> None:
    assert RunConfig(PlannerConfig(w=0.5)).label == "w=0.5"
    assert RunConfig(PlannerConfig()).label == "w=1"
    assert RunConfig(PlannerConfig(bound=1.25)).label == "bound 1.25"


def test_run_config_from_scenario_keeps_what_is_not_overridden(tmp_path) -> None:
    small = load_scenario("small")  # [planner] bound = 1.3, w_step = 0.1, criterion = "risk"
    c = RunConfig.from_scenario(small, lethal=1, seed=5, criterion="distance", w_step=None)
    assert (c.lethal, c.seed) == (True, 5)
    assert (c.planner.bound, c.planner.w, c.planner.w_step, c.planner.criterion) == (
        1.3, None, 0.1, "distance")
    import dataclasses

    bare = dataclasses.replace(small, planner=PlannerConfig())  # neither w nor bound
    assert RunConfig.from_scenario(bare).planner.w == 1.0
    line = RunConfig.from_scenario(_line(tmp_path))  # [planner] w = 0.0
    assert (line.planner.w, line.planner.bound, line.lethal, line.seed) == (0.0, None, False, 0)


def test_run_config_from_scenario_takes_a_w_override(tmp_path) -> None:
    """`w` is a PlannerConfig field like the others: given, it replaces the scenario's."""
    line = RunConfig.from_scenario(_line(tmp_path), w=0.5)  # [planner] w = 0.0
    assert (line.planner.w, line.planner.bound) == (0.5, None)
    small = RunConfig.from_scenario(load_scenario("small"), w=0.25, w_step=0.2)
    assert (small.planner.w, small.planner.bound, small.planner.w_step) == (0.25, 1.3, 0.2)
    assert RunConfig.from_scenario(_line(tmp_path), w=None).planner.w == 0.0


def test_a_uav_shot_down_stops_where_it_was_hit(tmp_path, caplog) -> None:
    """Lethal mode on the line scenario: the cells next to the agent are dangerous, so
    some seed loses the UAV; it senses nothing where it was hit and flies no further."""
    import logging

    sc = _line(tmp_path)
    with caplog.at_level(logging.INFO, logger="mission_planner.simulate"):
        runs = [simulate(sc, RunConfig(PlannerConfig(w=0.0), lethal=True, seed=s))
                for s in range(6)]
    lost = [r for r in runs if r.uavs[0].lost]
    assert lost and len(lost) < len(runs)
    for r in lost:
        (u,) = r.uavs
        assert not u.arrived and u.path[-1] in ROW[1:4] and u.path == ROW[:len(u.path)]
        assert r.visits[1][-1][2] == () and all(s for _, _, s in r.visits[1][:-1])
        assert r.mean()["lost"] == 1.0 and r.mean()["arrived"] == 0.0
    # the log says when and where, once per loss (5 s a cell)
    shots = [m.getMessage() for m in caplog.records if "shot down" in m.getMessage()]
    assert shots == [f"t={5.0 * (len(r.uavs[0].path) - 1):.1f} s: UAV 1 shot down over "
                     f"{r.uavs[0].path[-1]}" for r in lost]


@pytest.mark.parametrize("planner", [
    PlannerConfig(bound=1.3, w_step=0.25, criterion="distance", search="sweep",
                  cost="survival", psi=0.04),
    PlannerConfig(bound=1.2, criterion="risk", search="exact"),
])
def test_mission_planner_plans_with_every_setting_of_the_run(planner: PlannerConfig) -> None:
    """MissionPlanner.plan is the planner of the run's [planner] settings: its psi (or the
    scenario's uniform psi), cost, w step, criterion and search."""
    import numpy as np

    from mission_planner.habitat import uniform_psi
    from mission_planner.simulate import MissionPlanner
    from mission_planner.sweep import Planner, PlanRequest, l_min

    small = load_scenario("small")
    mp = MissionPlanner(small, RunConfig(planner))
    assert mp.scenario is small
    psi = planner.psi if planner.psi is not None else uniform_psi(small.grid, small.threat)
    assert mp.psi == psi
    danger = np.random.default_rng(4).random((small.grid.ny, small.grid.nx)) ** 2
    s, g = (0, 0), (small.grid.nx - 1, small.grid.ny - 2)
    reqs = [PlanRequest(s, g, planner.bound * l_min(s, g))]
    want = Planner(psi, planner.cost).choose(danger, reqs, w=planner.w, w_step=planner.w_step,
                                             criterion=planner.criterion,
                                             search=planner.search)
    assert mp.plan(danger, reqs) == want
    default = Planner(psi).choose(danger, reqs)
    assert want != default  # the settings matter on this map
