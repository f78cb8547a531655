"""Tasks: one (scenario, factor levels, seed) each, run as one in-process `simulate`.

A task is a small picklable value (the scenario travels as its TOML text or its
generator settings), so the same task runs the same way in a local worker process or on
a Dask worker. Its id is a hash of what it computes, which is how `--resume` knows it.
The worker side keeps built scenarios in a per-process cache; the numba kernels are
compiled (or loaded from numba's on-disk cache) once per process, not per task.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import time
from dataclasses import dataclass
from typing import Any

from mavplan.experiments.spec import ExperimentSpec, ScenarioSource
from mission_planner.scenario import CommsConfig, Scenario
from mission_planner.simulate import RunConfig, simulate
from mission_planner.sweep import l_min

__all__ = ["ROW_COLUMNS", "Task", "configure", "expand", "run_batch", "run_task"]

TASK_VERSION = 2  # bump when a task's rows would change for the same inputs

COMM_FACTORS = {"comm_range_m": "range_m", "comm_relay": "relay",
                "comm_latency_s": "latency_s", "comm_loss": "loss",
                "comm_recovery": "recovery"}
SENSOR_FACTORS = {"sensor_false_positive": "false_positive",
                  "sensor_false_negative": "false_negative"}

# column -> arrow type name; every row has all of them (results.py builds the schema)
ROW_COLUMNS: dict[str, str] = {
    "task": "string", "source": "string", "scenario": "string", "seed": "int64",
    "planner": "string", "w": "float64", "bound": "float64", "w_step": "float64",
    "criterion": "string", "cost": "string", "lethal": "bool_",
    "comms": "bool_", "comm_range_m": "float64", "comm_relay": "bool_",
    "comm_latency_s": "float64", "comm_loss": "float64", "comm_recovery": "bool_",
    "sensor_false_positive": "float64", "sensor_false_negative": "float64",
    "uav": "int64", "arrived": "bool_", "lost": "bool_", "survived": "bool_",
    "prior_danger_sum": "float64", "posterior_danger_sum": "float64",
    "distance_cells": "float64", "distance_m": "float64", "l_min": "float64",
    "time_ratio": "float64", "safety_final": "float64", "safety_truth": "float64",
    "replans": "int64",
}


@dataclass(frozen=True)
class Task:
    source: ScenarioSource
    levels: tuple[tuple[str, Any], ...]   # factor name -> level, spec order
    seed: int

    @property
    def id(self) -> str:
        doc = {"v": TASK_VERSION, "scenario": self.source.identity(),
               "levels": [[k, _jsonable(v)] for k, v in self.levels], "seed": self.seed}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]

    def level(self, name: str, default: Any = None) -> Any:
        return dict(self.levels).get(name, default)


def _jsonable(v: Any) -> Any:
    return "inf" if isinstance(v, float) and math.isinf(v) else v


def expand(spec: ExperimentSpec) -> list[Task]:
    """Every task of a spec: scenarios x planner modes x other factors x seeds.

    The levels of `w` and of `bound` are the planner modes (a fixed w each, a w sweep
    each), as with `mavplan simulate --w ... --bound ...`; the other factors cross.
    """
    factors = dict(spec.factors)
    modes: list[tuple[tuple[str, Any], ...]] = [(("w", w),) for w in factors.pop("w", ())]
    modes += [(("bound", b),) for b in factors.pop("bound", ())]
    if not modes:
        modes = [()]
    names = list(factors)
    crossed = list(itertools.product(*(factors[n] for n in names)))
    tasks: list[Task] = []
    for source in spec.sources:
        for mode in modes:
            for combo in crossed:
                levels = mode + tuple(zip(names, combo, strict=True))
                tasks.extend(Task(source, levels, seed) for seed in spec.seeds)
    return tasks


# ------------------------------------------------------------------ worker side

_SCENARIOS: dict[tuple[str, int], Scenario] = {}


def _scenario(task: Task) -> Scenario:
    key = (task.source.identity(), task.seed if task.source.generator is not None else -1)
    sc = _SCENARIOS.get(key)
    if sc is None:
        if len(_SCENARIOS) > 256:
            _SCENARIOS.clear()
        sc = _SCENARIOS[key] = task.source.build(task.seed)
    return sc


def configure(task: Task) -> tuple[Scenario, RunConfig]:
    """The scenario (with the task's link model and sensor noise) and run settings of a
    task."""
    sc = _scenario(task)
    comm = {COMM_FACTORS[k]: v for k, v in task.levels if k in COMM_FACTORS}
    if comm:
        sc = dataclasses.replace(sc, comms=dataclasses.replace(sc.comms or CommsConfig(),
                                                               **comm))
    noise = {SENSOR_FACTORS[k]: v for k, v in task.levels if k in SENSOR_FACTORS}
    if noise:
        sc = dataclasses.replace(sc, sensor=dataclasses.replace(sc.sensor, **noise))
    over: dict[str, Any] = {k: v for k, v in task.levels
                            if k in ("w_step", "criterion", "cost", "lethal")}
    base = RunConfig.from_scenario(sc, **over)
    if task.level("w") is not None:
        base = dataclasses.replace(base, planner=dataclasses.replace(
            base.planner, w=task.level("w"), bound=None))
    elif task.level("bound") is not None:
        base = dataclasses.replace(base, planner=dataclasses.replace(
            base.planner, w=None, bound=task.level("bound")))
    return sc, dataclasses.replace(base, seed=task.seed)


def run_task(task: Task) -> list[dict[str, Any]]:
    """The rows of one task: one per UAV, every factor as a column."""
    sc, cfg = configure(task)
    p = cfg.planner
    result = simulate(sc, cfg)
    c = sc.comms or CommsConfig()
    common: dict[str, Any] = {
        "task": task.id, "source": task.source.label, "scenario": sc.name, "seed": task.seed,
        "planner": cfg.label, "w": math.nan if p.w is None else p.w,
        "bound": math.nan if p.bound is None else p.bound, "w_step": p.w_step,
        "criterion": p.criterion, "cost": p.cost, "lethal": cfg.lethal,
        "comms": sc.comms is not None, "comm_range_m": c.range_m, "comm_relay": c.relay,
        "comm_latency_s": c.latency_s, "comm_loss": c.loss, "comm_recovery": c.recovery,
        "sensor_false_positive": sc.sensor.false_positive,
        "sensor_false_negative": sc.sensor.false_negative,
    }
    rows = []
    for u in result.uavs:
        spec = sc.uav(u.id)
        rows.append({**common, "uav": u.id, "arrived": u.arrived, "lost": u.lost,
                     "survived": not u.lost, "prior_danger_sum": u.prior_danger_sum,
                     "posterior_danger_sum": u.posterior_danger_sum,
                     "distance_cells": u.distance_cells, "distance_m": u.distance_m,
                     "l_min": l_min(spec.start, spec.goal), "time_ratio": u.time_ratio,
                     "safety_final": u.safety_final, "safety_truth": u.safety_truth,
                     "replans": u.replans})
    return rows


def run_batch(tasks: list[Task]) -> tuple[list[dict[str, Any]], float]:
    """Rows of several tasks, and the seconds they took (the engine sizes batches by it)."""
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for t in tasks:
        rows.extend(run_task(t))
    return rows, time.perf_counter() - t0
