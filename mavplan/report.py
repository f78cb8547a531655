"""Text tables the CLI prints: the plan table and the paper's Table 2."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    cells = [[str(h) for h in headers]] + [[_fmt(v) for v in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = []
    for k, r in enumerate(cells):
        lines.append("  ".join(c.rjust(widths[i]) if i else c.ljust(widths[i])
                               for i, c in enumerate(r)))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def table2(runs: Sequence[Mapping[str, Any]], n_uavs: int) -> str:
    """The paper's Table 2: one row per run, fleet averages."""
    headers = ["run", "prior sum", "posterior sum", "distance (cells)", "distance (m)",
               "time ratio", "arrived", "lost", "replans"]
    rows = []
    for run in runs:
        m = run["mean"]
        label = f"bound {run['bound']:g}" if run.get("bound") is not None else f"w={run['w']:g}"
        rows.append([label, m["prior_danger_sum"], m["posterior_danger_sum"],
                     m["distance_cells"], m["distance_m"], m["time_ratio"],
                     f"{int(m['arrived'])}/{n_uavs}", int(m["lost"]), f"{m['replans']:.1f}"])
    return table(headers, rows)
