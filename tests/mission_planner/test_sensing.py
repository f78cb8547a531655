"""The shared sensor model: passes over cell centres, readings from the truth, seeded noise."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mission_planner.habitat import sense_block, truth_occupancy
from mission_planner.scenario import Scenario, SensorConfig, load_scenario
from mission_planner.sensing import (
    BlockSensor,
    CellSensor,
    CellTracker,
    grid_velocity,
    noise_rng,
)


@pytest.fixture(scope="module")
def small() -> Scenario:
    return load_scenario("small")


def fly_row(sensor: CellSensor, v: float, u0: float, u1: float, speed: float,
            dt: float) -> list[tuple[tuple[int, int], float]]:
    """Samples along a straight line of constant v, at `speed` cells/s every dt seconds."""
    out = []
    n = int(round((u1 - u0) / (speed * dt)))
    for k in range(n + 1):
        t = k * dt
        out += [(r.cell, r.time_s) for r in sensor.sample(t, u0 + speed * t, v, speed, 0.0)]
    return out


def test_tracker_fires_once_per_centre_at_closest_approach() -> None:
    tr = CellTracker(10, 10)
    events = []
    for k in range(0, 81):  # u from 0.5 to 4.5 through centres, 0.05 cells a sample
        t = k * 0.1
        events += tr.update(0.5 + 0.05 * k, 3.5, t, 0.5, 0.0)
    cells = [e.cell for e in events]
    assert cells == [(0, 3), (1, 3), (2, 3), (3, 3), (4, 3)]
    for e in events:  # centre u = x + 0.5 reached at t = 2 * x
        assert e.time_s == pytest.approx(2.0 * e.cell[0], abs=1e-9)


def test_tracker_times_between_samples_by_velocity() -> None:
    tr = CellTracker(10, 10, max_shift_s=1.0)
    events = []
    # samples at u = 1.4 and 1.7 (t = 0, 1): centre 1.5 reached at t = 1/3
    for t, u in ((0.0, 1.4), (1.0, 1.7), (2.0, 2.0)):
        events += tr.update(u, 1.5, t, 0.3, 0.0)
    assert [e.cell for e in events] == [(1, 1)]
    assert events[0].time_s == pytest.approx(1.0 / 3.0)


def test_tracker_ignores_passes_wider_than_a_quarter_cell() -> None:
    tr = CellTracker(10, 10)
    events = []
    for k in range(100):
        events += tr.update(0.5 + 0.05 * k, 3.8, k * 0.1, 0.5, 0.0)  # 0.3 cells off centre
    events += tr.flush()
    assert events == []


def test_tracker_hovering_fires_at_once_and_not_again() -> None:
    tr = CellTracker(5, 5)
    assert [e.cell for e in tr.update(2.6, 2.4, 1.0)] == [(2, 2)]
    assert tr.update(2.55, 2.45, 2.0) == []
    assert tr.last == (2, 2)


def test_tracker_off_grid_is_not_sensed() -> None:
    tr = CellTracker(3, 3)
    assert tr.update(-0.5, 1.5, 0.0) == [] and tr.update(3.5, 1.5, 1.0) == []


def test_flush_reports_the_pending_pass() -> None:
    tr = CellTracker(5, 5)
    assert tr.update(1.4, 1.5, 0.0, 1.0, 0.0) == []  # approaching, closest pass still ahead
    ev = tr.flush()
    assert [e.cell for e in ev] == [(1, 1)]
    assert tr.flush() == []


def test_block_sensor_without_noise_reads_the_truth(small: Scenario) -> None:
    sensor = BlockSensor(small, noise_rng(0, 1))
    truth = truth_occupancy(small.grid, small.threat)
    assert sensor.read((8, 5)) == sense_block((8, 5), truth)
    assert ((8, 5), True) in sensor.read((8, 5))
    assert len(sensor.read((0, 0))) == 4  # corner: off-grid cells skipped


def test_block_sensor_noise_is_seeded_per_vehicle(small: Scenario) -> None:
    noisy = dataclasses.replace(small, sensor=SensorConfig(0.3, 0.3))
    a = [BlockSensor(noisy, noise_rng(7, 2)).read((5, 5)) for _ in range(2)]
    assert a[0] == a[1]  # same seed and system id: same draws
    truth = sense_block((5, 5), truth_occupancy(small.grid, small.threat))
    runs = [BlockSensor(noisy, noise_rng(7, sysid)) for sysid in (1, 2, 3, 4)]
    readings = [[s.read((5, 5)) for _ in range(5)] for s in runs]
    assert len({str(r) for r in readings}) > 1  # other vehicles draw otherwise
    flips = sum(o != t for r in readings for block in r for o, t in zip(block, truth,
                                                                       strict=True))
    assert flips > 0


def test_cell_sensor_reports_every_centre_on_a_row(small: Scenario) -> None:
    sensor = CellSensor(small, sysid=1, seed=0)
    got = fly_row(sensor, 2.5, 0.5, 5.9, speed=0.3, dt=0.02)
    assert [c for c, _ in got] == [(x, 2) for x in range(6)]
    for c, t in got:
        assert t == pytest.approx((c[0]) / 0.3, abs=1e-6)


def test_cell_sensor_same_reports_at_other_sample_rates(small: Scenario) -> None:
    """A daemon sampling positions at 10 Hz sees the same cells and times as a SITL at
    100 Hz: the closest approach is computed, not sampled."""
    fine = fly_row(CellSensor(small, 1, 0), 6.5, 0.5, 9.5, speed=0.3, dt=0.01)
    coarse = fly_row(CellSensor(small, 1, 0, max_shift_s=0.1), 6.5, 0.5, 9.5, speed=0.3,
                     dt=0.1)
    assert [c for c, _ in fine] == [c for c, _ in coarse]
    for (_, a), (_, b) in zip(fine, coarse, strict=True):
        assert a == pytest.approx(b, abs=1e-6)


def test_cell_sensor_goal_reported_once(small: Scenario) -> None:
    sensor = CellSensor(small, 1, 0)
    sensor.sample(0.0, 14.35, 6.5, 1.0, 0.0)  # approaching the centre of (14, 6)
    r = sensor.goal((15, 6), 3.0)
    assert [x.cell for x in r] == [(14, 6), (15, 6)]
    assert r[1].time_s == 3.0 and ((15, 6), False) in r[1].cells
    assert sensor.goal((15, 6), 4.0) == []
    assert sensor.last == (15, 6)


def test_grid_velocity_inverts_the_grid_rotation() -> None:
    # grid turned 90 deg: +v points east, +u points south
    vu, vv = grid_velocity(0.0, 10.0, 90.0, 5.0)
    assert (vu, vv) == pytest.approx((0.0, 2.0), abs=1e-12)
    vu, vv = grid_velocity(-10.0, 0.0, 90.0, 5.0)
    assert (vu, vv) == pytest.approx((2.0, 0.0), abs=1e-12)
    h = 30.0
    vu, vv = grid_velocity(3.0, 4.0, h, 1.0)
    assert math.hypot(vu, vv) == pytest.approx(5.0)
