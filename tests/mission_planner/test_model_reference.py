"""Table 2 figures of the in-process mission against values computed without its code.

One scenario is worked out by hand (the derivation is in the comments); the others are
recomputed by tests/mission_planner/reference_model.py, a plain second implementation of
the model, from the paths the simulation flew.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mission_planner.scenario import PlannerConfig, load_scenario
from mission_planner.simulate import RunConfig, simulate
from tests.mission_planner import reference_model as ref

BUNDLED = Path(__file__).resolve().parents[2] / "mission_planner" / "scenarios"

# A 5 x 3 grid, one agent at (2, 0), one UAV flying the middle row from (0, 1) to (4, 1).
LINE = """
name = "line"
[grid]
nx = 5
ny = 3
cell_size_m = 50.0
origin_lat = 47.0
origin_lon = 8.0
[threat]
n_hostile = 1
firing_strength = 0.5
agents = [[2, 0]]
[planner]
w = 0.0
[fleet]
altitude_m = 30.0
speed_mps = 10.0
[[fleet.uav]]
id = 1
start = [0, 1]
goal = [4, 1]
"""

# Two UAVs on parallel rows two cells apart, at the same speed: they reach their centres
# at the same instants, and UAV 1's sensing at an instant is what UAV 2 enters with.
PARALLEL = """
name = "parallel"
[grid]
nx = 7
ny = 5
cell_size_m = 30.0
origin_lat = -33.0
origin_lon = 151.0
[threat]
n_hostile = 2
firing_strength = 0.4
agents = [[3, 2, 0.9], [5, 4, 0.2]]
[intel]
empty = [[6, 0]]
[planner]
w = 0.0
[fleet]
altitude_m = 30.0
speed_mps = 8.0
[[fleet.uav]]
id = 1
start = [0, 1]
goal = [6, 1]
[[fleet.uav]]
id = 2
start = [0, 3]
goal = [6, 3]
"""


def _load(tmp_path: Path, text: str, name: str):
    p = tmp_path / f"{name}.toml"
    p.write_text(text, "utf-8")
    return load_scenario(str(p))


def test_hand_computed_line_scenario(tmp_path: Path) -> None:
    sc = _load(tmp_path, LINE, "line")
    (u,) = simulate(sc, RunConfig(PlannerConfig(w=0.0))).uavs
    # w = 0: the straight row is the only path of length 4 (any diagonal step is longer)
    assert u.path == [(0, 1), (1, 1), (2, 1), (3, 1), (4, 1)]
    # Take-off at (0, 1) senses x 0..1, y 0..2: six cells, all empty, so
    # q = (n_HA - n_V) / (n_C - v) = (1 - 0) / (15 - 6) = 1/9.
    # Entering (1, 1), the unknown cells within reach are (2, 1) (ring N1, k 0.5) and
    # (2, 0), (2, 2), (3, 1) (ring N2, k 0.25); each holds p_O * fs * k:
    #   P_s(1, 1) = 1 - (1 - 1/9 * 0.5 * 0.5) (1 - 1/9 * 0.5 * 0.25)^3
    #             = 1 - (35/36) (71/72)^3
    p11 = 1 - (35 / 36) * (71 / 72) ** 3
    # Sensing at (1, 1) covers x 0..2 and finds the agent at (2, 0): v = 9, n_V = 1, so
    # q = 0 and the belief is the truth from then on. Entering (2, 1): agent one cell south
    # (N1): 0.5 * 0.5 = 0.25; (3, 1): agent diagonal (N2): 0.5 * 0.25 = 0.125; (4, 1):
    # agent two east and one south, outside the kernel: 0.
    assert u.prior_danger_sum == pytest.approx(p11 + 0.25 + 0.125 + 0.0, abs=1e-12)
    # With the final (= true) knowledge, (1, 1) is diagonal to the agent: 0.125.
    assert u.posterior_danger_sum == pytest.approx(0.125 + 0.25 + 0.125, abs=1e-12)
    assert u.safety_final == pytest.approx(0.875 * 0.75 * 0.875, abs=1e-12)
    assert u.safety_truth == pytest.approx(0.875 * 0.75 * 0.875, abs=1e-12)
    assert u.distance_cells == 4.0
    assert u.time_ratio == 1.0
    assert u.distance_m == pytest.approx(200.0, rel=1e-4)  # 4 cells of 50 m
    assert u.arrived and not u.lost


def _compare(result_uavs, rows: dict[int, ref.Row]) -> None:
    for u in result_uavs:
        r = rows[u.id]
        assert u.prior_danger_sum == pytest.approx(r.prior_danger_sum, abs=1e-9), u.id
        assert u.posterior_danger_sum == pytest.approx(r.posterior_danger_sum, abs=1e-9), u.id
        assert u.distance_cells == pytest.approx(r.distance_cells, abs=1e-9), u.id
        assert u.distance_m == pytest.approx(r.distance_m, rel=1e-4), u.id
        assert u.time_ratio == pytest.approx(r.time_ratio, abs=1e-9), u.id
        assert u.safety_final == pytest.approx(r.safety_final, abs=1e-9), u.id
        assert u.safety_truth == pytest.approx(r.safety_truth, abs=1e-9), u.id


def test_same_instant_sensing_is_seen_in_uav_id_order(tmp_path: Path) -> None:
    sc = _load(tmp_path, PARALLEL, "parallel")
    run = simulate(sc, RunConfig(PlannerConfig(w=0.0)))
    paths = {u.id: u.path for u in run.uavs}
    assert paths[1] == [(x, 1) for x in range(7)] and paths[2] == [(x, 3) for x in range(7)]
    rows = ref.table2(ref.world_from_toml(PARALLEL), paths)
    _compare(run.uavs, rows)
    # per-agent strengths (0.9, 0.2) make the truth differ from the belief (fs 0.4)
    u1 = next(u for u in run.uavs if u.id == 1)
    assert u1.safety_truth != pytest.approx(u1.safety_final, abs=1e-6)


@pytest.mark.parametrize("config", [RunConfig(PlannerConfig(w=1.0)),
                                    RunConfig(PlannerConfig(w=0.5)),
                                    RunConfig(PlannerConfig(bound=1.3))],
                         ids=["w1", "w0.5", "bound1.3"])
def test_small_scenario_table2_matches_the_reference(config: RunConfig) -> None:
    sc = load_scenario("small")
    run = simulate(sc, config)
    paths = {u.id: u.path for u in run.uavs}
    rows = ref.table2(ref.world_from_toml((BUNDLED / "small.toml").read_text("utf-8")), paths)
    _compare(run.uavs, rows)
    # the run learned something on the way: the prior and the posterior sums differ
    assert any(abs(r.prior_danger_sum - r.posterior_danger_sum) > 1e-3 for r in rows.values())


def test_fleet_mean_is_the_plain_average() -> None:
    sc = load_scenario("small")
    run = simulate(sc, RunConfig(PlannerConfig(w=0.5)))
    mean = run.mean()
    for key in ("prior_danger_sum", "posterior_danger_sum", "distance_cells",
                "time_ratio", "safety_final", "safety_truth"):
        vals = [getattr(u, key) for u in run.uavs]
        assert mean[key] == pytest.approx(math.fsum(vals) / len(vals), abs=1e-12), key
    assert mean["arrived"] == float(len(run.uavs))
    assert mean["lost"] == 0.0
