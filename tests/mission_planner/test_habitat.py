"""Danger maps and belief (MODEL.md sections 2-4) against hand-computed values."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from mission_planner.habitat import (
    Belief,
    Kernel,
    danger_map,
    path_danger,
    sense_block,
    truth_danger,
    uniform_psi,
)
from mission_planner.scenario import Grid, Threat, parse_scenario

GRID = Grid(nx=5, ny=4, cell_size_m=10.0, origin_lat=47.0, origin_lon=8.0)


def strength(cells: list[tuple[int, int]], fs: float = 0.5, grid: Grid = GRID) -> np.ndarray:
    a = np.zeros((grid.ny, grid.nx))
    for x, y in cells:
        a[y, x] = fs
    return a


def test_single_agent_in_corner_rings() -> None:
    d = danger_map(strength([(0, 0)]), Kernel())
    assert d[0, 0] == pytest.approx(0.5)          # O: fs * 1
    assert d[0, 1] == pytest.approx(0.25)         # N1 east
    assert d[1, 0] == pytest.approx(0.25)         # N1 north
    assert d[1, 1] == pytest.approx(0.125)        # N2 diagonal
    assert d[0, 2] == pytest.approx(0.125)        # N2 two east
    assert d[2, 0] == pytest.approx(0.125)        # N2 two north
    assert d[1, 2] == 0.0 and d[2, 1] == 0.0 and d[0, 3] == 0.0
    assert np.count_nonzero(d) == 6               # the other rings fall off the grid


def test_agent_on_far_edge() -> None:
    d = danger_map(strength([(4, 3)]), Kernel())
    assert d[3, 4] == pytest.approx(0.5)
    assert d[3, 3] == pytest.approx(0.25) and d[2, 4] == pytest.approx(0.25)
    assert d[2, 3] == pytest.approx(0.125) and d[3, 2] == pytest.approx(0.125)
    assert d[1, 4] == pytest.approx(0.125)


def test_two_agents_combine_as_independent_shots() -> None:
    d = danger_map(strength([(1, 1), (2, 1)]), Kernel())
    assert d[1, 1] == pytest.approx(1 - (1 - 0.5) * (1 - 0.25))
    # (1, 2) is N1 of (1, 1) and N2 (diagonal) of (2, 1)
    assert d[2, 1] == pytest.approx(1 - (1 - 0.25) * (1 - 0.125))


def test_kernel_weights_are_configurable() -> None:
    d = danger_map(strength([(2, 2)], fs=1.0), Kernel(k_o=0.9, k_n1=0.3, k_n2=0.1))
    assert d[2, 2] == pytest.approx(0.9)
    assert d[2, 3] == pytest.approx(0.3)
    assert d[3, 3] == pytest.approx(0.1)
    assert d[2, 0] == pytest.approx(0.1)


def test_prior_before_and_after_observations() -> None:
    b = Belief(GRID, Threat(n_hostile=4))
    assert b.prior == pytest.approx(4 / 20)
    b.observe([((0, 0), True), ((1, 0), False), ((2, 0), False)])
    assert b.prior == pytest.approx((4 - 1) / (20 - 3))
    occ = b.occupancy()
    assert occ[0, 0] == 1.0 and occ[0, 1] == 0.0 and occ[3, 4] == pytest.approx(3 / 17)


def test_prior_clamped_and_fully_observed() -> None:
    b = Belief(GRID, Threat(n_hostile=1))
    b.observe([((0, 0), True), ((1, 0), True)])   # more found than announced
    assert b.prior == 0.0
    b.observe([((x, y), False) for x in range(5) for y in range(4)])
    assert b.prior == 0.0 and b.n_observed == 20


def test_repeated_observation_is_idempotent() -> None:
    b = Belief(GRID, Threat(n_hostile=3))
    obs = [((1, 1), True), ((2, 1), False)]
    assert len(b.observe(obs)) == 2
    state, version, d = b.state.copy(), b.version, b.danger().copy()
    assert b.observe(obs) == []
    assert b.version == version
    assert np.array_equal(b.state, state) and np.array_equal(b.danger(), d)


def test_merge_is_order_independent() -> None:
    a, b = Belief(GRID, Threat(n_hostile=3)), Belief(GRID, Threat(n_hostile=3))
    a.observe([((1, 1), False)])
    a.observe([((1, 1), True)])
    b.observe([((1, 1), True)])
    b.observe([((1, 1), False)])
    assert np.array_equal(a.state, b.state) and a.prior == b.prior


def test_full_knowledge_reduces_eq3_to_eq2() -> None:
    sc = parse_scenario({
        "grid": {"nx": 8, "ny": 6, "cell_size_m": 10.0, "origin_lat": 1.0, "origin_lon": 2.0},
        "threat": {"n_hostile": 3, "agents": [[0, 0], [4, 3], [7, 5]]},
        "fleet": {"altitude_m": 30.0, "speed_mps": 10.0,
                  "uav": [{"id": 1, "start": [0, 5], "goal": [7, 0]}]},
    }, "t.toml")
    b = Belief(sc.grid, sc.threat)
    agents = set(sc.threat.agents)
    b.observe([((x, y), (x, y) in agents) for x in range(8) for y in range(6)])
    assert np.allclose(b.danger(), truth_danger(sc))


def test_uniform_psi_interior_value() -> None:
    grid = Grid(nx=30, ny=30, cell_size_m=1.0, origin_lat=0.0, origin_lon=0.0)
    threat = Threat(n_hostile=90)
    q = 90 / 900
    interior = 1 - (1 - q * 0.5) * (1 - q * 0.25) ** 4 * (1 - q * 0.125) ** 8
    b = Belief(grid, threat)
    assert b.danger()[15, 15] == pytest.approx(interior)
    assert uniform_psi(grid, threat) == pytest.approx(float(b.danger().mean()))
    assert uniform_psi(grid, threat) < interior   # edges have fewer neighbours


def test_sense_block_clips_at_corner() -> None:
    truth = np.zeros((4, 5), dtype=bool)
    truth[0, 1] = True
    block = dict(sense_block((0, 0), truth))
    assert set(block) == {(0, 0), (1, 0), (0, 1), (1, 1)}
    assert block[(1, 0)] is True and block[(0, 0)] is False


def test_path_danger_excludes_start() -> None:
    d = np.array([[0.5, 0.1, 0.2]])
    r, s = path_danger(d, [(0, 0), (1, 0), (2, 0)])
    assert r == pytest.approx(0.3)
    assert s == pytest.approx(0.9 * 0.8)


# --------------------------------------------------------------- belief bookkeeping

THREAT = Threat(n_hostile=3, agents=((1, 1), (4, 3), (0, 3)))


def test_observe_returns_only_the_new_information() -> None:
    b = Belief(GRID, THREAT)
    assert b.version == 0
    got = b.observe([((5, 0), True), ((1, 1), True), ((0, 4), False), ((2, 2), True),
                     ((3, 0), False)])
    # off-grid cells (x = 5, y = 4) are skipped, not the end of the list
    assert got == [((1, 1), True), ((2, 2), True), ((3, 0), False)]
    assert (b.n_observed, b.n_occupied, b.version) == (3, 2, 1)
    assert b.prior == pytest.approx((3 - 2) / (20 - 3))
    assert b.observe([((1, 1), True), ((3, 0), False)]) == []  # nothing new
    assert b.version == 1
    assert b.observe([((3, 0), True)]) == [((3, 0), True)]  # empty -> occupied wins
    assert (b.n_observed, b.n_occupied, b.version) == (3, 3, 2)


def test_edge_cells_are_observed() -> None:
    b = Belief(GRID, THREAT)
    assert b.observe([((4, 3), True), ((4, 0), False), ((0, 3), False)]) == [
        ((4, 3), True), ((4, 0), False), ((0, 3), False)]


def test_known_and_observed_cells() -> None:
    b = Belief(GRID, THREAT)
    b.observe([((4, 1), True), ((2, 3), False)])
    assert [b.known(c) for c in [(4, 1), (2, 3), (1, 4 - 1), (1, 0)]] == [1, 0, -1, -1]
    assert sorted(b.observed_cells()) == [((2, 3), False), ((4, 1), True)]


def test_copy_is_independent() -> None:
    b = Belief(GRID, THREAT)
    b.observe([((1, 1), True)])
    d = b.danger()
    c = b.copy()
    assert c.grid == GRID and c.threat == THREAT
    assert (c.n_observed, c.n_occupied, c.version) == (1, 1, 1)
    assert c.danger() is d  # the cached map travels with the copy
    c.observe([((2, 2), False)])
    assert b.known((2, 2)) == -1 and b.n_observed == 1 and b.danger() is d
    assert c.known((1, 1)) == 1 and c.n_observed == 2


def test_danger_map_is_cached_read_only() -> None:
    b = Belief(GRID, THREAT)
    d = b.danger()
    assert not d.flags.writeable
    assert b.danger() is d
    b.observe([((0, 0), False)])
    assert b.danger() is not d


def test_a_belief_adopts_the_map_of_an_equal_belief() -> None:
    ahead = Belief(GRID, THREAT)
    ahead.observe([((1, 1), True), ((3, 2), False)])
    d = ahead.danger()
    run = Belief(GRID, THREAT)
    run.observe([((3, 2), False)])
    run.observe([((1, 1), True)])  # the same cells, learned in another order
    assert run.adopt_danger(ahead)
    assert run.danger() is d  # taken, not computed again
    run.observe([((0, 0), False)])
    assert run.danger() is not d  # and dropped once this belief learns more


def test_a_belief_keeps_its_own_map_when_the_other_knows_something_else() -> None:
    ahead = Belief(GRID, THREAT)
    ahead.observe([((1, 1), False)])
    d = ahead.danger()
    run = Belief(GRID, THREAT)
    run.observe([((3, 2), False)])  # as many cells known, the same prior: other cells
    assert run.prior == ahead.prior
    assert not run.adopt_danger(ahead)
    assert run.danger() is not d
    assert run.danger()[1, 1] > d[1, 1]


def test_a_belief_adopts_nothing_from_one_without_a_map() -> None:
    ahead = Belief(GRID, THREAT)
    run = Belief(GRID, THREAT)
    assert not run.adopt_danger(ahead)
    other_threat = Belief(GRID, Threat(n_hostile=THREAT.n_hostile + 1,
                                       firing_strength=THREAT.firing_strength))
    other_threat.danger()
    assert not run.adopt_danger(other_threat)  # the same cells, another prior


def test_from_scenario_applies_the_intel() -> None:
    sc = parse_scenario(tomllib.loads(SCENARIO_WITH_INTEL), "intel.toml")
    b = Belief.from_scenario(sc)
    assert sorted(b.observed_cells()) == [((0, 0), False), ((2, 1), True), ((3, 3), False)]
    assert Belief.from_scenario(sc, with_intel=False).n_observed == 0


SCENARIO_WITH_INTEL = """
name = "intel"
[grid]
nx = 5
ny = 4
cell_size_m = 10.0
origin_lat = 47.0
origin_lon = 8.0
[threat]
n_hostile = 2
agents = [[2, 1], [4, 0]]
[intel]
occupied = [[2, 1]]
empty = [[0, 0], [3, 3]]
[fleet]
altitude_m = 30.0
speed_mps = 5.0
[[fleet.uav]]
id = 1
start = [0, 0]
goal = [4, 3]
"""


def test_truth_occupancy_marks_the_agents() -> None:
    from mission_planner.habitat import truth_occupancy

    occ = truth_occupancy(GRID, THREAT)
    assert occ.dtype == bool and occ.shape == (4, 5)
    assert sorted((int(x), int(y)) for y, x in zip(*np.nonzero(occ), strict=True)) == [
        (0, 3), (1, 1), (4, 3)]


def test_sense_block_is_the_3x3_block_clipped_at_the_border() -> None:
    truth = np.zeros((4, 5), dtype=bool)
    truth[1, 1] = truth[3, 4] = True
    assert sense_block((1, 1), truth) == [
        ((0, 0), False), ((1, 0), False), ((2, 0), False),
        ((0, 1), False), ((1, 1), True), ((2, 1), False),
        ((0, 2), False), ((1, 2), False), ((2, 2), False)]
    assert sense_block((4, 3), truth) == [((3, 2), False), ((4, 2), False),
                                          ((3, 3), False), ((4, 3), True)]


def test_path_danger_of_short_paths() -> None:
    d = np.full((4, 5), 0.25)
    assert path_danger(d, []) == (0.0, 1.0)
    assert path_danger(d, [(0, 0)]) == (0.0, 1.0)  # nothing entered
    assert path_danger(d, [(0, 0), (1, 1)]) == (0.25, 0.75)


def test_kernel_from_threat_keeps_each_ring_weight() -> None:
    k = Kernel.from_threat(Threat(n_hostile=1, k_o=0.9, k_n1=0.3, k_n2=0.1))
    assert (k.k_o, k.k_n1, k.k_n2) == (0.9, 0.3, 0.1)
    assert sorted({w for _, _, w in k.offsets()}) == [0.1, 0.3, 0.9]
    assert len(Kernel(k_n2=0.0).offsets()) == 5  # a zero ring adds no offsets
def test_belief_danger_equals_danger_map_to_the_bit_as_observations_come() -> None:
    from mission_planner.habitat import Belief, danger_map, sense_block, truth_occupancy
    from mission_planner.scenario import load_scenario

    sc = load_scenario("paper")
    truth = truth_occupancy(sc.grid, sc.threat)
    belief = Belief.from_scenario(sc)
    rng = np.random.default_rng(3)
    for _ in range(25):
        x, y = int(rng.integers(0, sc.grid.nx)), int(rng.integers(0, sc.grid.ny))
        belief.observe(sense_block((x, y), truth))
        probe = [(int(a), int(b)) for a, b in zip(rng.integers(0, sc.grid.nx, 5),
                                                  rng.integers(0, sc.grid.ny, 5), strict=True)]
        point = [belief.danger_at(c) for c in probe]   # before the map is cached
        ref = danger_map(belief.occupancy() * sc.threat.firing_strength, belief.kernel)
        assert np.array_equal(belief.danger(), ref)
        assert point == [float(ref[c[1], c[0]]) for c in probe]


def test_belief_danger_at_reads_the_cached_map_once_it_is_computed() -> None:
    from mission_planner.habitat import Belief, danger_map
    from mission_planner.scenario import Grid, Threat

    belief = Belief(Grid(7, 5, 10.0, 47.0, 8.0), Threat(n_hostile=2, firing_strength=0.6))
    belief.observe([((3, 2), True), ((4, 2), False)])
    ref = danger_map(belief.occupancy() * 0.6, belief.kernel)
    cached = belief.danger()          # the map is cached from here on
    assert np.array_equal(cached, ref)
    cells = [(x, y) for y in range(5) for x in range(7)]
    assert [belief.danger_at(c) for c in cells] == [float(ref[y, x]) for x, y in cells]
    assert belief.danger_at((3, 3)) > belief.danger_at((0, 0)) > 0.0   # next to the agent


@pytest.mark.parametrize("seed", range(6))
def test_belief_danger_stays_bit_equal_to_danger_map_with_any_kernel_and_upgrades(
        seed: int) -> None:
    from mission_planner.habitat import Belief, Kernel, danger_map
    from mission_planner.scenario import Grid, Threat

    rng = np.random.default_rng(seed)
    nx, ny = int(rng.integers(1, 12)), int(rng.integers(1, 12))
    ks = [float(v) for v in rng.choice([0.0, 0.1, 0.3, 0.5, 1.0], 3)]
    threat = Threat(n_hostile=3, firing_strength=float(rng.uniform(0.2, 1.0)), k_o=ks[0],
                    k_n1=ks[1], k_n2=ks[2])
    belief = Belief(Grid(nx, ny, 10.0, 47.0, 8.0), threat)
    for _ in range(12):
        cells = [((int(rng.integers(-1, nx + 1)), int(rng.integers(-1, ny + 1))),
                  bool(rng.random() < 0.3)) for _ in range(int(rng.integers(0, 6)))]
        belief.observe(cells)   # empty cells later seen occupied are upgraded
        ref = danger_map(belief.occupancy() * threat.firing_strength, Kernel.from_threat(threat))
        assert np.array_equal(belief.danger(), ref)
