"""One campaign from start to summary: check everything, run what is not done, summarise.

Every check (spec, flags, scheduler reachable, output folder) comes before the first
file is written, so bad input leaves nothing behind.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mavplan.experiments.engines import (
    DaskEngine,
    Engine,
    LocalEngine,
    check_scheduler_address,
    run_campaign,
)
from mavplan.experiments.plots import write_plots
from mavplan.experiments.progress import Progress
from mavplan.experiments.results import ResultStore, ResultWriter
from mavplan.experiments.spec import ExperimentSpec, bundled_specs, load_spec
from mavplan.experiments.summary import task_means, write_summary
from mavplan.experiments.tasks import Task, expand
from mission_planner.errors import InputError

__all__ = ["CampaignReport", "Interrupted", "prepare", "run"]

log = logging.getLogger(__name__)


@dataclass
class CampaignReport:
    spec: ExperimentSpec
    out: Path
    total: int
    skipped: int
    ran: int
    files: list[Path]


class Interrupted(Exception):
    """Ctrl-C: `done` tasks are in the results (the rest can be `--resume`d)."""

    def __init__(self, done: int, total: int, out: Path) -> None:
        super().__init__(f"interrupted: {done} of {total} tasks are in {out}; "
                         "run again with --resume to finish")
        self.done, self.total, self.out = done, total, out


@dataclass
class Plan:
    spec: ExperimentSpec
    spec_text: str
    tasks: list[Task]
    out: Path
    workers: int | None
    scheduler: str | None
    resume: bool


def prepare(spec_ref: str, out: Path | None, workers: int | None, scheduler: str | None,
            resume: bool) -> Plan:
    """Read and check everything; raises InputError naming the field or flag."""
    if workers is not None and workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    if scheduler is None and os.environ.get("DASK_SCHEDULER_ADDRESS"):
        address = os.environ["DASK_SCHEDULER_ADDRESS"]
        try:
            scheduler = check_scheduler_address(address)
        except InputError:
            raise InputError(f"DASK_SCHEDULER_ADDRESS: expected tcp://HOST:PORT, got "
                             f"{address!r}") from None
    elif scheduler is not None:
        scheduler = check_scheduler_address(scheduler)
    if scheduler is not None and workers is not None:
        raise InputError("--workers: not used with a Dask scheduler (its workers run the "
                         "tasks); give one or the other")
    spec = load_spec(spec_ref)
    out = out if out is not None else Path(f"experiment-{spec.name}")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    if ResultStore(out).has_results() and not resume:
        raise InputError(f"--out: {out} already holds results; add --resume to continue "
                         "that campaign, or choose another folder")
    text = (_bundled_text(spec_ref) if spec_ref in bundled_specs() and
            Path(spec_ref).suffix != ".toml" else Path(spec_ref).read_text("utf-8"))
    return Plan(spec=spec, spec_text=text, tasks=expand(spec), out=out, workers=workers,
                scheduler=scheduler, resume=resume)


def _bundled_text(name: str) -> str:
    from importlib import resources

    from mavplan.experiments.spec import SPECS_PACKAGE

    return resources.files(SPECS_PACKAGE).joinpath(name + ".toml").read_text("utf-8")


def run(plan: Plan, show_progress: bool = True,
        announce: Callable[[int, int, int], None] | None = None) -> CampaignReport:
    """Run the tasks not yet in `plan.out`, then write summary.md, summary.csv and plots.

    `announce(to_run, already_done, workers)` is called once the engine is up.

    Raises
    ------
    InputError
        if the scheduler cannot be reached (nothing is written then).
    Interrupted
        on Ctrl-C, after the workers are stopped; finished tasks are kept.
    """
    store = ResultStore(plan.out)
    done_ids = store.done_tasks() if plan.resume else set()
    # in id (hash) order: slow and fast settings mix, so the rate and time left are honest
    todo = sorted((t for t in plan.tasks if t.id not in done_ids), key=lambda t: t.id)
    skipped = len(plan.tasks) - len(todo)
    engine: Engine | None = None
    if todo:
        engine = (DaskEngine(plan.scheduler) if plan.scheduler is not None
                  else LocalEngine(plan.workers))
    if announce is not None:
        announce(len(todo), skipped, engine.workers if engine is not None else 0)
    plan.out.mkdir(parents=True, exist_ok=True)
    (plan.out / "spec.toml").write_text(plan.spec_text, "utf-8")
    ran = 0
    if engine is not None:
        bar = Progress(len(todo)) if show_progress else None
        log.info("%d tasks to run (%d already done) on %d workers", len(todo), skipped,
                 engine.workers)

        writer = ResultWriter(store)

        def on_batch(rows: list[dict[str, object]], n: int) -> None:
            nonlocal ran
            writer.add(rows)
            ran += n
            if bar is not None:
                bar.update(ran)

        try:
            run_campaign(todo, engine, on_batch)
        except KeyboardInterrupt:
            writer.flush()   # every finished task is kept
            if bar is not None:
                bar.close()
            raise Interrupted(skipped + ran, len(plan.tasks), plan.out) from None
        finally:
            writer.flush()
        if bar is not None:
            bar.close()
    wanted = {t.id for t in plan.tasks}  # the folder may hold other specs' tasks too
    rows = [r for r in store.read().to_pylist() if r["task"] in wanted]
    plots = write_plots(task_means(rows), plan.out) if rows else []
    md, csv_path = write_summary(rows, plan.out, f"Experiment {plan.spec.name}", plots)
    files = [md, csv_path] + [plan.out / p for p in plots]
    return CampaignReport(spec=plan.spec, out=plan.out, total=len(plan.tasks),
                          skipped=skipped, ran=ran, files=files)
