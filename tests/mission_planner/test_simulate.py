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
