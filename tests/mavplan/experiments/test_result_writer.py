"""Rows of finished tasks are gathered into few Parquet parts, and none is lost."""

from __future__ import annotations

from pathlib import Path

from mavplan.experiments.results import ResultStore, ResultWriter
from mavplan.experiments.spec import load_spec
from mavplan.experiments.tasks import expand, run_task
from tests.mavplan.experiments.helpers import write_spec


def _rows(tmp_path: Path) -> list[list[dict[str, object]]]:
    return [run_task(t) for t in expand(load_spec(str(write_spec(tmp_path, seeds=2))))]


def test_batches_within_the_period_share_a_part_and_flush_writes_the_rest(
        tmp_path: Path) -> None:
    batches = _rows(tmp_path)
    store = ResultStore(tmp_path / "out")
    writer = ResultWriter(store, flush_s=3600.0)
    for rows in batches:
        writer.add(rows)
    assert len(store.parts()) == 1            # the first batch at once, the rest held
    assert len(store.done_tasks()) == 1
    writer.flush()
    assert len(store.parts()) == 2
    assert store.done_tasks() == {str(rows[0]["task"]) for rows in batches}
    assert store.read().num_rows == sum(len(rows) for rows in batches)


def test_with_no_period_every_batch_is_a_part(tmp_path: Path) -> None:
    batches = _rows(tmp_path)
    store = ResultStore(tmp_path / "out")
    writer = ResultWriter(store, flush_s=0.0)
    for rows in batches:
        writer.add(rows)
    assert len(store.parts()) == len(batches)
