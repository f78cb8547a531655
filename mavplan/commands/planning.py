"""`mavplan scenarios`, `mavplan plan` and `mavplan simulate`.

The planner (numba kernels) is imported inside the commands that run it, so that
`mavplan --help` and the file and transfer commands start quickly.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mavplan.report import table, table2
from mission_planner.errors import InputError
from mission_planner.geojson_file import write_geojson
from mission_planner.habitat import Belief
from mission_planner.map_features import (
    DANGER_ALL_CELLS_UP_TO,
    DANGER_MIN_P,
    MapFeature,
    UavRoute,
    plan_features,
)
from mission_planner.plan_file import read_plan
from mission_planner.scenario import SEARCHES, Scenario, bundled_names, load_scenario

if TYPE_CHECKING:
    from mission_planner.schedule import ChangeRecord
    from mission_planner.simulate import RunConfig, RunResult


def register(sub: Any) -> None:
    p = sub.add_parser("scenarios", help="list the bundled scenarios",
                       description="List the bundled scenarios (a bundled name or a path "
                                   "to a .toml file is accepted wherever a scenario is).")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser(
        "plan", help="plan every UAV from what is known before take-off",
        description="Plan every UAV of SCENARIO from the belief before take-off (its intel) "
                    "and print a table, the --json document, or mission files (--out).")
    p.add_argument("scenario", metavar="SCENARIO", help="bundled name or path to a .toml file")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--w", type=float, help="fixed weight in [0, 1] (1: least danger, "
                                              "0: shortest)")
    mode.add_argument("--bound", type=float,
                      help="time bound B >= 1: paths of length <= B * L_min, found by --search")
    _planner_flags(p)
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write uav<ID>.plan, uav<ID>.waypoints, uav<ID>.fence.waypoints, "
                        "plan.json and plan.geojson (paths, waypoints, fences, start and "
                        "goal cells) into DIR")
    p.add_argument("--danger", action="store_true",
                   help="with --out: add the danger map before take-off to plan.geojson as "
                        f"cell polygons with property p_shot (every cell up to "
                        f"{DANGER_ALL_CELLS_UP_TO} cells, else cells with p_shot >= "
                        f"{DANGER_MIN_P:g})")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                   help="mission flavour for --out (default px4)")
    p.set_defaults(func=cmd_plan, needs_kernels=True)

    p = sub.add_parser(
        "simulate", help="fly the mission in process and print the paper's Table 2",
        description="Run the whole mission in process (docs/model.md#timing): UAVs sense, "
                    "share and replan. Several --w give one row each; --bound adds a row "
                    "searched by --search. Without either, the scenario's [planner] decides.")
    p.add_argument("scenario", metavar="SCENARIO", help="bundled name or path to a .toml file")
    p.add_argument("--w", type=float, action="append", default=[],
                   help="fixed weight in [0, 1]; repeat for several rows")
    p.add_argument("--bound", type=float, action="append", default=[],
                   help="time bound B >= 1 (searched by --search); repeatable")
    _planner_flags(p)
    p.add_argument("--seed", type=int, default=0, help="random seed (lethal mode)")
    p.add_argument("--lethal", action="store_true",
                   help="UAVs can be shot down (probability from the true agents)")
    p.add_argument("--json", action="store_true", help="print the runs as JSON")
    p.add_argument("--figures", type=Path, metavar="DIR",
                   help="write PNG figures (flown paths, hindsight paths) into DIR")
    p.set_defaults(func=cmd_simulate, needs_kernels=True)


def _planner_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--criterion", choices=("risk", "distance"),
                   help="bound mode: pick the least danger (risk) or least length")
    p.add_argument("--psi", type=float, help="distance normaliser (default: scenario, auto)")
    p.add_argument("--cost", choices=("linear", "survival"),
                   help="edge cost mode (docs/model.md#edge-cost; default linear)")
    p.add_argument("--w-step", type=float, dest="w_step", help="sweep step (default 0.1)")
    p.add_argument("--search", metavar="{sweep,larac,exact}",
                   help="bound mode: the paper's w sweep, LARAC (Lagrangian, with a lower "
                        "bound) or the exact label search for small grids (default: "
                        "scenario, larac)")


def check_flags(args: argparse.Namespace) -> None:
    ws = args.w if isinstance(args.w, list) else ([] if args.w is None else [args.w])
    bounds = args.bound if isinstance(args.bound, list) else (
        [] if args.bound is None else [args.bound])
    for w in ws:
        if not 0.0 <= w <= 1.0:
            raise InputError(f"--w: must be within [0, 1], got {w:g}")
    for b in bounds:
        if not b >= 1.0:
            raise InputError(f"--bound: must be >= 1, got {b:g}")
    if args.psi is not None and not args.psi > 0:
        raise InputError(f"--psi: must be > 0, got {args.psi:g}")
    if args.w_step is not None and not 0 < args.w_step <= 1:
        raise InputError(f"--w-step: must be within (0, 1], got {args.w_step:g}")
    if args.search is not None and args.search not in SEARCHES:
        raise InputError(f"--search: must be one of {', '.join(SEARCHES)}, got {args.search!r}")


def cmd_scenarios(args: argparse.Namespace) -> int:
    rows = []
    for name in bundled_names():
        s = load_scenario(name)
        mode = (f"bound {s.planner.bound:g}" if s.planner.bound is not None
                else f"w={s.planner.fixed_w:g}")
        if s.schedule:
            mode += f", {len(s.schedule)} change{'s' if len(s.schedule) > 1 else ''} in flight"
        rows.append([name, f"{s.grid.nx} x {s.grid.ny}", f"{s.grid.cell_size_m:g} m",
                     len(s.fleet.uavs), s.threat.n_hostile, mode])
    print(table(["name", "grid", "cell", "UAVs", "hostile", "planner"], rows))
    return 0


def _config(scenario: Scenario, args: argparse.Namespace, w: float | None,
            bound: float | None) -> RunConfig:
    from mission_planner.simulate import RunConfig

    over: dict[str, Any] = {"criterion": args.criterion, "psi": args.psi, "cost": args.cost,
                            "w_step": args.w_step, "search": args.search}
    base = RunConfig.from_scenario(scenario, **over)
    if w is not None:
        base = replace(base, planner=replace(base.planner, w=w, bound=None))
    elif bound is not None:
        base = replace(base, planner=replace(base.planner, w=None, bound=bound))
    if scenario.schedule:  # the changes in flight must apply on top of these flags too
        from mission_planner.schedule import check_schedule

        check_schedule(scenario.schedule, [u.id for u in scenario.fleet.uavs],
                       base.planner, scenario.source)
    return base


def plan_document(scenario: Scenario, config: RunConfig) -> dict[str, Any]:
    """The `mavplan plan --json` document."""
    from mission_planner import plan_fleet

    fleet_plan = plan_fleet(scenario, config)
    pc = config.planner
    doc: dict[str, Any] = {"scenario": scenario.name, "psi": fleet_plan.psi,
                           "mode": pc.mode, "cost": pc.cost, "uavs": []}
    if pc.bound is not None:
        doc["bound"] = pc.bound
        doc["criterion"] = pc.criterion
        doc["search"] = pc.search
    for uid, c in fleet_plan.choices.items():
        u = scenario.uav(uid)
        p = c.chosen
        entry: dict[str, Any] = {
            "id": u.id, "start": list(u.start), "goal": list(u.goal), "w": p.w,
            "path": [list(cell) for cell in p.path], "length": p.length,
            "danger_sum": p.danger_sum, "cost": p.cost, "safety": p.safety}
        if pc.bound is not None:
            entry["bound"] = pc.bound
            entry["budget"] = c.budget
            entry["candidates"] = [cand.w for cand in c.candidates]
            summary = c.summary()
            entry.update({k: summary[k] for k in ("search", "searches", "risk", "lower_bound",
                                                  "gap")})
        doc["uavs"].append(entry)
    return doc


def cmd_plan(args: argparse.Namespace) -> int:
    check_flags(args)
    scenario = load_scenario(args.scenario)
    config = _config(scenario, args, args.w, args.bound)
    if args.danger and args.out is None:
        raise InputError("--danger: needs --out DIR (the danger map goes into plan.geojson)")
    doc = plan_document(scenario, config)
    if args.out is not None:
        _write_out(scenario, doc, args.out, args.autopilot, args.danger)
    if args.json:
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    p = config.planner
    mode = f"bound {p.bound:g}, criterion {p.criterion}" if p.bound is not None \
        else f"fixed w={p.fixed_w:g}"
    print(f"scenario {scenario.name}: {len(doc['uavs'])} UAVs, {mode}, psi {doc['psi']:.4g}, "
          f"cost {p.cost}")
    rows = [[u["id"], tuple(u["start"]), tuple(u["goal"]), u["w"], u["length"], u["danger_sum"],
             u["cost"], u["safety"]] for u in doc["uavs"]]
    print(table(["uav", "start", "goal", "w", "length", "danger sum", "cost", "safety"], rows))
    if args.out is not None:
        print(f"wrote missions to {args.out}")
    return 0


def _write_out(scenario: Scenario, doc: dict[str, Any], out: Path, autopilot: str,
               danger: bool = False) -> None:
    """Everything or nothing: files are written to a temporary folder, then moved in."""
    try:
        from mavplan.commands.missions import write_mission_outputs
    except ImportError as exc:  # pragma: no cover - during development only
        raise InputError(f"--out: mission writers unavailable: {exc}") from None
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    from mission_planner.habitat import Belief

    belief = Belief.from_scenario(scenario)
    occupied = [c for c, occ in belief.observed_cells() if occ]
    paths = {u["id"]: [tuple(c) for c in u["path"]] for u in doc["uavs"]}
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=".mavplan-") as tmp:
        tmp_dir = Path(tmp)
        write_mission_outputs(scenario, paths, occupied, tmp_dir, autopilot)
        (tmp_dir / "plan.json").write_text(json.dumps(doc, indent=2) + "\n", "utf-8")
        features = _map_features(scenario, doc, tmp_dir, belief, danger)
        write_geojson(tmp_dir / "plan.geojson", features, scenario.name)
        n_danger = sum(f.kind == "danger" for f in features)
        if danger and n_danger < scenario.grid.n_cells:
            print(f"plan.geojson: danger map of {n_danger} of {scenario.grid.n_cells} cells "
                  f"(p_shot >= {DANGER_MIN_P:g} on grids over {DANGER_ALL_CELLS_UP_TO} cells)",
                  file=sys.stderr)
        out.mkdir(exist_ok=True)
        for f in sorted(tmp_dir.iterdir()):
            shutil.move(str(f), out / f.name)


def _map_features(scenario: Scenario, doc: dict[str, Any], plans_dir: Path, belief: Belief,
                  danger: bool) -> list[MapFeature]:
    """plan.geojson's features, from the plan document and the .plan files just written."""
    stats = ("w", "length", "danger_sum", "cost", "safety")
    routes = [UavRoute(u["id"], [tuple(c) for c in u["path"]],
                       read_plan(plans_dir / f"uav{u['id']}.plan"),
                       {k: u[k] for k in stats}) for u in doc["uavs"]]
    return plan_features(scenario, routes, belief.danger() if danger else None)
class _Progress:
    """Progress of a simulation on stderr, once it has run for PROGRESS_AFTER_S: a line
    rewritten in place on a terminal, else one line every PROGRESS_EVERY_S."""

    PROGRESS_AFTER_S = 3.0
    PROGRESS_EVERY_S = 5.0

    def __init__(self, label: str, interactive: bool) -> None:
        self.label = label
        self.interactive = interactive
        self.t0 = time.monotonic()
        self.last = self.t0
        self.shown = False

    def __call__(self, t: float, done: int, total: int) -> None:
        now = time.monotonic()
        if now - self.t0 < self.PROGRESS_AFTER_S:
            return
        every = 0.2 if self.interactive else self.PROGRESS_EVERY_S
        if self.shown and now - self.last < every:
            return
        self.last, self.shown = now, True
        line = (f"{self.label}: simulated {t:.1f} s, {done}/{total} UAVs done, "
                f"{now - self.t0:.0f} s elapsed")
        print(f"\r{line}" if self.interactive else line, end="" if self.interactive else "\n",
              file=sys.stderr, flush=True)

    def close(self, duration_s: float) -> None:
        if self.shown:
            end = f"{self.label}: done in {duration_s:.1f} s"
            print(f"\r{end}" + " " * 20 if self.interactive else end, file=sys.stderr,
                  flush=True)


def change_lines(result: RunResult) -> list[str]:
    """One line per scheduled change and effect: when it was due, who adopted it, when."""
    groups: dict[tuple[float, str], list[ChangeRecord]] = {}
    for c in result.changes:
        groups.setdefault((c.t_s, c.effect), []).append(c)
    out = []
    for (t_s, effect), cs in groups.items():
        first, last = min(c.applied_s for c in cs), max(c.applied_s for c in cs)
        ids = ", ".join(str(c.uav) for c in sorted(cs, key=lambda c: c.uav))
        who = f"UAV {ids}" if len(cs) == 1 else f"UAVs {ids}"
        out.append(f"change at t = {t_s:g} s ({effect}): {who}, each at its next cell "
                   f"centre, {first:.1f}-{last:.1f} s")
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    from mission_planner import plan_fleet, simulate

    check_flags(args)
    if args.figures is not None and args.figures.exists() and not args.figures.is_dir():
        raise InputError(f"--figures: {args.figures} exists and is not a folder")
    scenario = load_scenario(args.scenario)
    configs = [_config(scenario, args, w, None) for w in args.w]
    configs += [_config(scenario, args, None, b) for b in args.bound]
    if not configs:
        configs = [_config(scenario, args, None, None)]
    configs = [replace(c, lethal=args.lethal, seed=args.seed) for c in configs]
    runs = []
    interactive = sys.stderr.isatty()
    for cfg in configs:
        meter = _Progress(cfg.label, interactive)
        result = simulate(scenario, cfg, progress=meter)
        meter.close(result.duration_s)
        runs.append(result)
        if args.figures is not None:
            tag = cfg.label.replace(" ", "").replace("=", "")
            from mavplan.figures import changes_title, draw_paths

            then = changes_title((c.t_s, c.effect) for c in result.changes)
            draw_paths(scenario, {u.id: u.path for u in result.uavs},
                       f"{scenario.name}: flown paths, {cfg.label}{then}",
                       args.figures / f"{scenario.name}_{tag}_flown.png",
                       marks=[(c.cell, f"change: {c.effect}") for c in result.changes])
            draw_paths(scenario, plan_fleet(scenario, cfg, result.final_belief).paths,
                       f"{scenario.name}: paths with final knowledge at take-off, {cfg.label}",
                       args.figures / f"{scenario.name}_{tag}_hindsight.png")
    doc: dict[str, Any] = {"scenario": scenario.name, "runs": [r.to_json() for r in runs]}
    if args.json:
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print(f"scenario {scenario.name}: {len(scenario.fleet.uavs)} UAVs, psi {runs[0].psi:.4g}"
          + (f", lethal (seed {args.seed})" if args.lethal else ""))
    print(table2(doc["runs"], len(scenario.fleet.uavs)))
    for r in runs:
        for line in change_lines(r):
            print(f"{r.config.label}: {line}")
    if args.figures is not None:
        print(f"figures in {args.figures}")
    return 0
