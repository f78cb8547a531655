"""The Parquet dataset of a campaign: parts of finished tasks, each written atomically.

Finished tasks' rows go to `results/part-<hash>.parquet` through a temporary file and a
rename, so a campaign killed at any moment leaves only whole tasks behind; `--resume`
reads the `task` column of the parts to skip what is done. `ResultWriter` gathers the
rows of the batches that finish within `FLUSH_S` into one part: the campaign's own
process then takes little CPU from the workers (a part costs it about 5 ms), and a
SIGKILL loses at most the last `FLUSH_S` of finished work (run again by `--resume`).
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from mavplan.experiments.tasks import ROW_COLUMNS

__all__ = ["FLUSH_S", "ResultStore", "ResultWriter", "SCHEMA"]

SCHEMA = pa.schema([(name, getattr(pa, kind)()) for name, kind in ROW_COLUMNS.items()])
PART_GLOB = "part-*.parquet"
FLUSH_S = 2.0


class ResultStore:
    """The `results/` folder under a campaign's `--out`."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.folder = out / "results"

    def has_results(self) -> bool:
        return self.folder.is_dir() and any(self.folder.glob(PART_GLOB))

    def parts(self) -> list[Path]:
        return sorted(self.folder.glob(PART_GLOB)) if self.folder.is_dir() else []

    def done_tasks(self) -> set[str]:
        if not self.parts():
            return set()
        # the folder as one dataset (files starting with "." are skipped: unfinished parts)
        col = pq.read_table(self.folder, columns=["task"], schema=SCHEMA).column("task")
        return set(col.to_pylist())

    def append(self, rows: list[dict[str, Any]]) -> Path | None:
        """Write one batch's rows; nothing if there are none."""
        if not rows:
            return None
        self.folder.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist(rows, schema=SCHEMA)
        tasks = sorted({r["task"] for r in rows})
        name = hashlib.sha256("\n".join(tasks).encode()).hexdigest()[:16]
        final = self.folder / f"part-{name}.parquet"
        tmp = self.folder / f".tmp-{name}-{os.getpid()}.parquet"
        pq.write_table(table, tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
        return final

    def read(self) -> pa.Table:
        """Every row, sorted by task and UAV (the order does not depend on the engine)."""
        parts = self.parts()
        if not parts:
            return SCHEMA.empty_table()
        table = pq.read_table(self.folder, schema=SCHEMA)
        return table.sort_by([("task", "ascending"), ("uav", "ascending")])


class ResultWriter:
    """Rows of finished tasks, written as one part once `flush_s` has passed since the
    last (the first batch at once, so results show up early); `flush` writes the rest."""

    def __init__(self, store: ResultStore, flush_s: float = FLUSH_S) -> None:
        self.store = store
        self.flush_s = flush_s
        self.pending: list[dict[str, Any]] = []
        self.last = -math.inf
        self.parts_written = 0

    def add(self, rows: list[dict[str, Any]]) -> None:
        self.pending.extend(rows)
        if time.monotonic() - self.last >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.store.append(self.pending)
            self.parts_written += 1
            self.pending = []
        self.last = time.monotonic()


def rows_of(table: pa.Table) -> Iterable[dict[str, Any]]:
    return table.to_pylist()
