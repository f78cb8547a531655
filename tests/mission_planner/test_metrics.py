"""Table 2 from recorded flights (mission_planner.metrics) against the plain reference model.

The flights here are made by hand (any 8-connected paths, not planned ones), with the
sensing a vehicle would report, so the check does not go through the planner or the
in-process simulation at all.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mission_planner.metrics import Flight, Visit, block_centre, evaluate, model_times
from mission_planner.scenario import Grid, load_scenario
from tests.mission_planner import reference_model as ref

SMALL_TOML = (Path(__file__).resolve().parents[2] / "mission_planner" / "scenarios"
              / "small.toml").read_text("utf-8")

# hand-made flights over the small scenario (16 x 12, agents on column 8 and elsewhere)
PATHS = {
    1: [(0, 2), (1, 3), (2, 3), (3, 3), (4, 4), (5, 4), (6, 5), (7, 6), (8, 6), (9, 6),
        (10, 6), (11, 6), (12, 6), (13, 6), (14, 6), (15, 6)],
    2: [(0, 6), (1, 6), (2, 7), (3, 8), (4, 8), (5, 8), (6, 8), (7, 8), (8, 8), (9, 8),
        (10, 7), (11, 7), (12, 7), (13, 7), (14, 6), (15, 6)],
    3: [(0, 10), (1, 10), (2, 9), (3, 9), (4, 9), (5, 9), (6, 8), (7, 7)],  # lost on the way
}


def _block(w: ref.World, centre: tuple[int, int]) -> tuple[tuple[tuple[int, int], bool], ...]:
    out = []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            x, y = centre[0] + dx, centre[1] + dy
            if 0 <= x < w.nx and 0 <= y < w.ny:
                out.append(((x, y), (x, y) in w.agents))
    return tuple(out)


# two UAVs abreast at the same speed: every centre is reached by both at one instant
ROWS = {1: [(x, 2) for x in range(16)], 2: [(x, 6) for x in range(16)]}


def _flights(w: ref.World, paths: dict[int, list[tuple[int, int]]] = PATHS,
             jitter_s: float = 0.0) -> list[Flight]:
    """Flights along paths; jitter_s puts UAV 1's clock late and the others' early."""
    flights = []
    for uid, path in paths.items():
        skew = jitter_s if uid == 1 else -jitter_s
        speed = w.uavs[uid][2]
        t, visits = 0.0, [Visit(0.0, path[0], _block(w, path[0]))]
        for a, b in zip(path, path[1:], strict=False):
            t += ref.step(a, b) * w.cell_size_m / speed
            visits.append(Visit(t + skew, b, _block(w, b)))
        flights.append(Flight(uid, visits, lost=uid == 3, replans=uid))
    return flights


def test_evaluate_matches_the_reference_model() -> None:
    sc = load_scenario("small")
    w = ref.world_from_toml(SMALL_TOML)
    rows = ref.table2(w, PATHS)
    got = {u.id: u for u in evaluate(sc, _flights(w))}
    for uid, r in rows.items():
        u = got[uid]
        assert u.prior_danger_sum == pytest.approx(r.prior_danger_sum, abs=1e-9)
        assert u.posterior_danger_sum == pytest.approx(r.posterior_danger_sum, abs=1e-9)
        assert u.distance_cells == pytest.approx(r.distance_cells, abs=1e-9)
        assert u.distance_m == pytest.approx(r.distance_m, rel=1e-4)
        assert u.time_ratio == pytest.approx(r.time_ratio, abs=1e-9)
        assert u.safety_final == pytest.approx(r.safety_final, abs=1e-9)
        assert u.safety_truth == pytest.approx(r.safety_truth, abs=1e-9)
        assert u.path == PATHS[uid]
        assert u.replans == uid


def test_arrival_and_loss_come_from_the_flight() -> None:
    sc = load_scenario("small")
    got = {u.id: u for u in evaluate(sc, _flights(ref.world_from_toml(SMALL_TOML)))}
    assert got[1].arrived and not got[1].lost
    assert got[2].arrived and not got[2].lost
    assert got[3].lost and not got[3].arrived


def test_model_times_recover_the_event_order_from_jittered_clocks() -> None:
    sc = load_scenario("small")
    w = ref.world_from_toml(SMALL_TOML)
    exact = [u.to_json() for u in evaluate(sc, _flights(w, ROWS))]
    # clocks a millisecond apart put UAV 2 first at each shared instant (the model says
    # UAV 1 first: it senses before UAV 2 enters), which changes UAV 2's prior sum ...
    skewed = _flights(w, ROWS, jitter_s=1e-3)
    assert [u.to_json() for u in evaluate(sc, skewed)] != exact
    # ... and the model's own times put them back in order
    assert [u.to_json() for u in evaluate(sc, skewed, use_model_times=True)] == exact


def test_model_times_are_step_length_over_speed() -> None:
    sc = load_scenario("small")
    f = Flight(1, [Visit(0.0, (0, 2)), Visit(9.0, (1, 3)), Visit(9.5, (2, 3))])
    size, speed = sc.grid.cell_size_m, sc.uav(1).speed_mps
    assert model_times(sc, f) == pytest.approx(
        [0.0, ref.DIAGONAL * size / speed, (ref.DIAGONAL + 1.0) * size / speed], abs=1e-12)


@pytest.mark.parametrize(("cells", "centre"), [
    ([(0, 0), (1, 0), (0, 1), (1, 1)], (0, 0)),            # south-west corner
    ([(4, 5), (5, 5), (4, 6), (5, 6)], (5, 6)),            # north-east corner of 6 x 7
    ([(2, 3), (3, 3), (4, 3)], None),                      # one row only: not a block
    ([], None),
])
def test_block_centre(cells, centre) -> None:
    grid = Grid(nx=6, ny=7, cell_size_m=10.0, origin_lat=0.0, origin_lon=0.0)
    assert block_centre(cells, grid) == centre


def test_block_centre_of_a_single_cell_grid() -> None:
    grid = Grid(nx=1, ny=1, cell_size_m=10.0, origin_lat=0.0, origin_lon=0.0)
    assert block_centre([(0, 0)], grid) == (0, 0)
