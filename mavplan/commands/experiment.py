"""`mavplan experiment` (Monte Carlo campaigns) and `mavplan generate` (random habitats)."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from mission_planner.errors import InputError, ScenarioError

EXPERIMENT_HELP = """\
Run every task of SPEC: each (scenario, factor levels, seed) is one in-process simulate
run. Rows (one per UAV per task) are appended to a Parquet dataset in DIR/results as
tasks finish; DIR/summary.md, DIR/summary.csv and PNG plots are written at the end.
SPEC is a TOML file or a bundled spec (paper-table2, comms); docs/experiments.md
describes the format. Tasks run on local worker processes, or with --scheduler (or
DASK_SCHEDULER_ADDRESS) on an existing Dask cluster, with identical results. Ctrl-C
stops cleanly and keeps what finished; --resume skips tasks already in DIR."""


def register(sub: Any) -> None:
    p = sub.add_parser("experiment", help="run a Monte Carlo campaign from a spec",
                       description=EXPERIMENT_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", metavar="SPEC.toml", help="spec file or bundled spec name")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: the number of cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler instead (default: "
                        "$DASK_SCHEDULER_ADDRESS if set, else local processes)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="results folder (default: experiment-<spec name>)")
    p.add_argument("--resume", action="store_true",
                   help="continue a campaign in DIR: skip the tasks already there")
    p.set_defaults(func=cmd_experiment)

    p = sub.add_parser(
        "generate", help="write one random habitat as a scenario file",
        description="Draw a random scenario from the [generator] table of SPEC (a file "
                    "with a [generator] table, or an experiment spec with [[generator]] "
                    "tables; bundled spec names work too) and write it as a scenario "
                    "TOML file that every command accepts.")
    p.add_argument("spec", metavar="SPEC", help="file with a [generator] table, or a spec")
    p.add_argument("--seed", type=int, required=True, metavar="N", help="habitat seed (>= 0)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.toml",
                   help="scenario file to write")
    p.add_argument("--generator", metavar="NAME",
                   help="which [[generator]] of the spec (default: the only one)")
    p.set_defaults(func=cmd_generate)


def cmd_experiment(args: argparse.Namespace) -> int:
    from mavplan.experiments.campaign import Interrupted, prepare, run
    from mavplan.experiments.results import ResultStore
    from mavplan.experiments.summary import design_cells, markdown_table, task_means

    plan = prepare(args.spec, args.out, args.workers, args.scheduler, args.resume)

    def announce(todo: int, done: int, workers: int) -> None:
        where = f"Dask scheduler {plan.scheduler}" if plan.scheduler else "local processes"
        print(f"experiment {plan.spec.name}: {len(plan.tasks)} tasks "
              f"({len(plan.spec.sources)} scenario entries, {len(plan.spec.seeds)} seeds), "
              f"{todo} to run on {workers} workers ({where}) -> {plan.out}", file=sys.stderr)

    try:
        report = run(plan, announce=announce)
    except Interrupted as exc:
        print(f"mavplan: {exc}", file=sys.stderr)
        return 130
    if report.skipped:
        print(f"{report.skipped} tasks were already done, {report.ran} run now",
              file=sys.stderr)
    wanted = {t.id for t in plan.tasks}
    rows = [r for r in ResultStore(plan.out).read().to_pylist() if r["task"] in wanted]
    print(markdown_table(design_cells(task_means(rows))), end="")
    print("wrote " + ", ".join(str(f) for f in report.files))
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from mavplan.experiments.spec import read_toml
    from mission_planner.generator import generate, parse_generator
    from mission_planner.scenario import load_scenario
    from mission_planner.scenario_toml import scenario_to_toml

    if args.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {args.seed}")
    out: Path = args.output
    if out.suffix != ".toml":
        raise InputError(f"-o: the scenario file must end in .toml, got {out}")
    if not out.parent.is_dir():
        raise InputError(f"-o: folder {out.parent} does not exist")
    data, src, _ = read_toml(args.spec)
    raw = data.get("generator")
    tables = [raw] if isinstance(raw, dict) else raw if isinstance(raw, list) else []
    if not tables or not all(isinstance(t, dict) for t in tables):
        raise InputError(f"{src}: generator: no [generator] table")
    try:
        specs = [parse_generator(t, src, f"generator[{i}]" if isinstance(raw, list)
                                 else "generator") for i, t in enumerate(tables)]
    except ScenarioError as exc:
        raise InputError(str(exc)) from None
    if args.generator is not None:
        specs = [g for g in specs if g.name == args.generator]
        if not specs:
            raise InputError(f"--generator: {src} has no generator named {args.generator!r}")
    elif len(specs) > 1:
        names = ", ".join(g.name for g in specs)
        raise InputError(f"--generator: {src} has several generators ({names}); pick one")
    scenario = generate(specs[0], args.seed)
    text = scenario_to_toml(scenario, comment=f"mavplan generate {args.spec} --seed "
                                              f"{args.seed} (generator {specs[0].name})")
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=".mavplan-", suffix=".toml")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, out)
    back = load_scenario(out)
    print(f"wrote {out}: {back.name}, {back.grid.nx} x {back.grid.ny} cells, "
          f"{back.threat.n_hostile} hostile agents, {len(back.fleet.uavs)} UAVs")
    return 0
