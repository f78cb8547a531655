"""Sensor noise as a factor: each level sets the scenario's [sensor] rates for its tasks."""

from __future__ import annotations

from pathlib import Path

from mavplan.experiments.spec import load_spec
from mavplan.experiments.tasks import configure, expand, run_task
from tests.mavplan.experiments.helpers import write_spec


def test_sensor_levels_cross_and_reach_the_simulation(tmp_path: Path) -> None:
    spec = write_spec(tmp_path, seeds=1,
                      factors="sensor_false_positive = [0.0, 0.4]\nsensor_false_negative = [0.3]")
    tasks = expand(load_spec(str(spec)))
    assert len(tasks) == 3 * 2   # 3 planner modes x 2 false-positive levels, 1 seed
    clean, noisy = (next(t for t in tasks if t.level("w") == 1.0
                         and t.level("sensor_false_positive") == fp) for fp in (0.0, 0.4))
    assert configure(noisy)[0].sensor.false_positive == 0.4
    assert configure(noisy)[0].sensor.false_negative == 0.3
    rows_clean, rows_noisy = run_task(clean), run_task(noisy)
    assert {r["sensor_false_positive"] for r in rows_noisy} == {0.4}
    assert {r["sensor_false_negative"] for r in rows_clean} == {0.3}
    # false alarms make the fleet believe in more danger than the clean sensor shows
    assert (sum(float(r["posterior_danger_sum"]) for r in rows_noisy)  # type: ignore[arg-type]
            != sum(float(r["posterior_danger_sum"]) for r in rows_clean))  # type: ignore[arg-type]
