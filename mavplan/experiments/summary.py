"""Means and 95% confidence intervals of a campaign's results (summary.md, summary.csv).

The unit of replication is the task: each task's fleet average (the paper's Table 2
row of one run) is one sample, so UAVs that flew together do not count as independent.
Intervals use Student's t with n - 1 degrees of freedom.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DESIGN_COLUMNS", "METRICS", "Cell", "design_cells", "factor_levels", "group_by",
           "task_means", "write_summary"]

# Table 2's columns, then survival and replans (fleet averages per task)
METRICS: dict[str, str] = {
    "prior_danger_sum": "prior sum", "posterior_danger_sum": "posterior sum",
    "distance_m": "distance (m)", "time_ratio": "time ratio", "survived": "survival",
    "arrived": "arrived", "replans": "replans", "safety_truth": "safety (truth)",
}
DESIGN_COLUMNS = ("source", "planner", "w_step", "criterion", "cost", "lethal", "comm_range_m",
                  "comm_relay", "comm_latency_s", "comm_loss", "comm_recovery",
                  "sensor_false_positive", "sensor_false_negative")

# two-sided 95% Student t quantiles, t_{0.975, df}
_T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
         9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131,
         16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093, 20: 2.086, 21: 2.080, 22: 2.074,
         23: 2.069, 24: 2.064, 25: 2.060, 26: 2.056, 27: 2.052, 28: 2.048, 29: 2.045,
         30: 2.042, 40: 2.021, 60: 2.000, 120: 1.980}


def t975(df: int) -> float:
    if df <= 0:
        return math.nan
    if df in _T975:
        return _T975[df]
    above = [k for k in _T975 if k > df]
    return _T975[min(above)] if above else 1.960


@dataclass
class Cell:
    """One group of tasks: its levels, and per metric (mean, CI half-width)."""

    levels: dict[str, Any]
    n: int
    stats: dict[str, tuple[float, float]]


def task_means(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One record per task: its design columns and the fleet average of each metric."""
    by_task: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_task.setdefault(r["task"], []).append(r)
    out = []
    for task in sorted(by_task):
        rs = by_task[task]
        rec: dict[str, Any] = {c: rs[0][c] for c in DESIGN_COLUMNS}
        rec.update({"task": task, "w": rs[0]["w"], "bound": rs[0]["bound"]})
        for m in METRICS:
            rec[m] = float(np.mean([float(r[m]) for r in rs]))
        out.append(rec)
    return out


def _stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=np.float64)
    if len(a) < 2:
        return float(a.mean()) if len(a) else math.nan, math.nan
    return float(a.mean()), float(t975(len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))


def _key(v: Any) -> Any:
    return (0, v) if isinstance(v, str) else (1, float(v))


def varying(records: Sequence[dict[str, Any]]) -> list[str]:
    """The design columns with more than one level (planner always)."""
    return [c for c in DESIGN_COLUMNS
            if c == "planner" or len({repr(r[c]) for r in records}) > 1]


def group_by(records: Sequence[dict[str, Any]], cols: Sequence[str]) -> list[Cell]:
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault(tuple(r[c] for c in cols), []).append(r)

    def order(item: tuple[tuple[Any, ...], list[dict[str, Any]]]) -> tuple[Any, ...]:
        key, rs = item
        # planner modes: fixed w descending, then bounds
        w = rs[0]["w"]
        mode = (0, -w) if w == w else (1, rs[0]["bound"])
        return tuple(mode if c == "planner" else _key(v) for c, v in zip(cols, key,
                                                                         strict=True))

    return [Cell(levels=dict(zip(cols, key, strict=True)), n=len(rs),
                 stats={m: _stats([r[m] for r in rs]) for m in METRICS})
            for key, rs in sorted(groups.items(), key=order)]


def design_cells(records: Sequence[dict[str, Any]]) -> list[Cell]:
    """Every combination of the levels that vary."""
    return group_by(records, varying(records))


def factor_levels(records: Sequence[dict[str, Any]]) -> dict[str, list[Cell]]:
    """Per varying factor, its levels averaged over everything else."""
    return {c: group_by(records, [c]) for c in varying(records)}


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:g}"
    return str(v)


def _cell_text(mean: float, half: float) -> str:
    if math.isnan(half):
        return f"{mean:.3f}" if abs(mean) < 1000 else f"{mean:.0f}"
    if abs(mean) >= 1000:
        return f"{mean:.0f} ± {half:.0f}"
    return f"{mean:.3f} ± {half:.3f}"


def markdown_table(cells: Sequence[Cell]) -> str:
    if not cells:
        return "(no results)\n"
    cols = list(cells[0].levels)
    head = cols + ["tasks"] + list(METRICS.values())
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in cells:
        vals = [_fmt(c.levels[k]) for k in cols] + [str(c.n)]
        vals += [_cell_text(*c.stats[m]) for m in METRICS]
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def write_summary(rows: Sequence[dict[str, Any]], out: Path, title: str,
                  plots: Sequence[str] = ()) -> tuple[Path, Path]:
    """summary.md (tables, 95% CIs) and summary.csv (every group, every metric)."""
    records = task_means(rows)
    cells = design_cells(records)
    per_factor = factor_levels(records)
    md = [f"# {title}", "",
          f"{len(records)} tasks, {len(rows)} UAV rows. Mean ± 95% confidence half-width "
          "over tasks (each task's fleet average is one sample).", "",
          "## Every combination", "", markdown_table(cells)]
    if len(per_factor) > 1:
        for name, fc in per_factor.items():
            md += [f"## By {name} (averaged over the other factors)", "", markdown_table(fc)]
    if plots:
        md += ["## Plots", ""] + [f"![{p}]({p})" for p in plots] + [""]
    md_path = out / "summary.md"
    md_path.write_text("\n".join(md), "utf-8")
    csv_path = out / "summary.csv"
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["group", *DESIGN_COLUMNS, "tasks",
                    *[f"{m}_{s}" for m in METRICS for s in ("mean", "ci95")]])
        groups = [("all", cells)] + [(f"by {n}", fc) for n, fc in per_factor.items()]
        for label, cs in groups:
            for c in cs:
                w.writerow([label, *[_fmt(c.levels[k]) if k in c.levels else "" for k in
                                     DESIGN_COLUMNS], c.n,
                            *[f"{v:.6g}" for m in METRICS for v in c.stats[m]]])
    return md_path, csv_path
