"""Table 2 from recorded flights (mission_planner.metrics) against the plain reference model.

The flights here are made by hand (any 8-connected paths, not planned ones), with the
sensing a vehicle would report, so the check does not go through the planner or the
in-process simulation at all.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mission_planner.metrics import Flight, Heard, Visit, block_centre, evaluate, model_times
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


def _row_flights(w: ref.World, times: list[float]) -> list[Flight]:
    """The ROWS flights, visit i at times[i], each visit with its sensed block."""
    return [Flight(uid, [Visit(times[i], c, _block(w, c)) for i, c in enumerate(path)])
            for uid, path in ROWS.items()]


def test_heard_tolerance_bounds_are_inclusive() -> None:
    """Visits one second apart and a tolerance of 0.5 s: reports exactly 0.5 s from a
    visit, or 0.5 s late, are of that instant (all values exact in binary)."""
    sc = load_scenario("small")
    w = ref.world_from_toml(SMALL_TOML)
    times = [float(i) for i in range(16)]
    flights = _row_flights(w, times)
    p1 = ROWS[1]
    reports = [(2.5, 2.5, 1, p1[2]),   # half a second after visit 2, at once: before it
               (4.5, 0.0, 1, p1[0]),   # half a second before visit 5, late: after it
               (7.0, 6.5, 1, p1[6])]   # at visit 7, half a second late: before it
    heard = {2: [Heard(a, sent, snd, _block(w, c)) for a, sent, snd, c in reports]}
    (_, u2) = sorted(evaluate(sc, flights, heard=heard, heard_tolerance_s=0.5),
                     key=lambda u: u.id)
    assert u2.prior_danger_sum == pytest.approx(
        _own_prior(w, 2, ROWS[2], times, reports, tol=0.5), abs=1e-9)


def test_a_flight_that_ends_short_of_its_goal_has_not_arrived() -> None:
    sc = load_scenario("small")
    w = ref.world_from_toml(SMALL_TOML)
    short = {1: PATHS[1][:-1], 2: PATHS[2]}
    got = {u.id: u for u in evaluate(sc, [f for f in _flights(w, short) if f.uav_id != 3])}
    assert not got[1].arrived and not got[1].lost
    assert got[2].arrived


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


def _own_prior(w: ref.World, uid: int, path: list[tuple[int, int]], times: list[float],
               reports: list[tuple[float, float, int, tuple[int, int]]],
               tol: float = 0.0) -> float:
    """The prior sum of a UAV that knows only its own sensing and the reports it heard.

    reports: (arrival, sent, sender, block centre). Before entering the cell of a visit
    the UAV has learnt every report that arrived earlier, and those arriving at that very
    instant sent then, without delay, by a UAV of lower id; "at that instant" and
    "without delay" are within `tol` seconds."""
    k = ref.Knowledge(w)
    pending = list(reports)
    total = 0.0
    for i, (cell, t) in enumerate(zip(path, times, strict=True)):
        for r in list(pending):
            arrival, sent, sender, centre = r
            if arrival < t - tol or (abs(arrival - t) <= tol and arrival - sent <= tol
                                     and sender < uid):
                ref.sense(w, k, centre)
                pending.remove(r)
        if i > 0:
            total += k.danger(cell)
        ref.sense(w, k, cell)
    return total


def test_heard_reports_give_each_uav_its_own_prior() -> None:
    sc = load_scenario("small")
    w = ref.world_from_toml(SMALL_TOML)
    dt = w.cell_size_m / w.uavs[1][2]
    times = [i * dt for i in range(16)]
    flights = _row_flights(w, times)
    p1, p2 = ROWS[1], ROWS[2]
    reports = {
        # to UAV 2: UAV 1's take-off block, arriving (late) just as UAV 2 reaches its
        # second cell; UAV 1's block at visit 2 at once (lower id: before UAV 2 enters);
        # its block at visit 4 half a step late; its block at visit 9 with the same
        # delay as the first, arriving after UAV 2 landed (never used)
        2: [(times[1], 0.0, 1, p1[0]), (times[2], times[2], 1, p1[2]),
            (times[4] + dt / 2, times[4], 1, p1[4]), (times[15] + dt, times[14], 1, p1[9])],
        # to UAV 1: UAV 2's block at visit 3 at once (higher id: after UAV 1 enters),
        # and its block at visit 6 a whole step late
        1: [(times[3], times[3], 2, p2[3]), (times[7], times[6], 2, p2[6])],
    }
    heard = {uid: [Heard(a, s, snd, _block(w, c)) for a, s, snd, c in rs]
             for uid, rs in reports.items()}
    got = {u.id: u for u in evaluate(sc, flights, heard=heard)}
    shared = {u.id: u for u in evaluate(sc, flights)}
    for uid, path in ROWS.items():
        expected = _own_prior(w, uid, path, times, reports[uid])
        assert got[uid].prior_danger_sum == pytest.approx(expected, abs=1e-9)
        assert got[uid].prior_danger_sum != pytest.approx(shared[uid].prior_danger_sum)
        # the rest of the row does not depend on what was heard
        assert got[uid].posterior_danger_sum == shared[uid].posterior_danger_sum
    # clocks a millisecond late put UAV 2's visits after the reports due at them; the
    # model's times put them back
    late = [Flight(f.uav_id, [Visit(v.time_s + 1e-3 * (f.uav_id == 2), v.cell, v.sensed)
                              for v in f.visits]) for f in flights]
    skewed = {u.id: u for u in evaluate(sc, late, heard=heard)}
    assert skewed[2].prior_danger_sum != pytest.approx(got[2].prior_danger_sum)
    modelled = {u.id: u for u in evaluate(sc, late, use_model_times=True, heard=heard)}
    assert [modelled[i].prior_danger_sum for i in (1, 2)] == [
        got[i].prior_danger_sum for i in (1, 2)]
    # a UAV that heard nothing knows only its own sensing
    alone = {u.id: u for u in evaluate(sc, flights, heard={2: heard[2]})}
    assert alone[1].prior_danger_sum == pytest.approx(
        _own_prior(w, 1, p1, times, []), abs=1e-9)
    assert alone[2].prior_danger_sum == got[2].prior_danger_sum


def test_heard_reports_within_the_tolerance_are_that_instant() -> None:
    sc = load_scenario("small")
    w = ref.world_from_toml(SMALL_TOML)
    dt = w.cell_size_m / w.uavs[1][2]
    times = [i * dt for i in range(16)]
    flights = _row_flights(w, times)
    # UAV 1's block at visit 2, heard by UAV 2 at once but stamped 1 ms late
    late = {2: [Heard(times[2] + 1e-3, times[2], 1, _block(w, ROWS[1][2]))]}
    exact = _own_prior(w, 2, ROWS[2], times, [(times[2], times[2], 1, ROWS[1][2])])
    after = _own_prior(w, 2, ROWS[2], times, [(times[2] + 1e-3, times[2], 1, ROWS[1][2])])
    assert exact != pytest.approx(after)
    by_default = {u.id: u for u in evaluate(sc, flights, heard=late)}
    assert by_default[2].prior_danger_sum == pytest.approx(after, abs=1e-9)
    tolerant = {u.id: u for u in evaluate(sc, flights, heard=late, heard_tolerance_s=2e-3)}
    assert tolerant[2].prior_danger_sum == pytest.approx(exact, abs=1e-9)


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
    ([(x, y) for x in (1, 2, 3) for y in (4, 5, 6)], (2, 5)),  # a whole block inside
    ([(x, y) for x in (0, 1) for y in (2, 3, 4)], (0, 3)),  # on the west border
    ([(x, y) for x in (2, 3) for y in (2, 3, 4)], None),  # two columns inside: no centre
    ([(x, y) for x in (1, 2, 3) for y in (0, 1)], (2, 0)),  # on the south border
    ([], None),
])
def test_block_centre(cells, centre) -> None:
    grid = Grid(nx=6, ny=7, cell_size_m=10.0, origin_lat=0.0, origin_lon=0.0)
    assert block_centre(cells, grid) == centre


def test_block_centre_of_a_single_cell_grid() -> None:
    grid = Grid(nx=1, ny=1, cell_size_m=10.0, origin_lat=0.0, origin_lon=0.0)
    assert block_centre([(0, 0)], grid) == (0, 0)
