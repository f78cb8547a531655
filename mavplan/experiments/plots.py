"""PNG plots of a campaign: each is drawn only when the results hold what it needs.

- `danger_time_vs_w.png`: prior / posterior danger sums and time ratio against w
  (fixed-w runs; no lethal mode);
- `survival_vs_w.png`: survival rate against w in lethal mode;
- `pareto.png`: every planner setting's mean danger against mean length, the Pareto
  front (less of both) joined;
- `comms.png`: danger and replans against comm range and against latency.
Error bars are 95% confidence intervals over tasks (summary.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mavplan.experiments.summary import Cell, group_by

__all__ = ["write_plots"]


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _errorbars(ax: Any, xs: list[float], cells: list[Cell], metric: str, label: str) -> None:
    ys = [c.stats[metric][0] for c in cells]
    es = [0.0 if math.isnan(c.stats[metric][1]) else c.stats[metric][1] for c in cells]
    ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=label)


def _vs_w(records: Sequence[dict[str, Any]], out: Path) -> list[str]:
    import matplotlib.pyplot as plt

    made: list[str] = []
    fixed = [r for r in records if r["w"] == r["w"]]
    if len({r["w"] for r in fixed}) < 2:
        return made
    safe = [r for r in fixed if not r["lethal"]]
    if len({r["w"] for r in safe}) >= 2:
        cells = sorted(group_by(safe, ["w"]), key=lambda c: c.levels["w"])
        xs = [c.levels["w"] for c in cells]
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
        _errorbars(a1, xs, cells, "prior_danger_sum", "prior sum")
        _errorbars(a1, xs, cells, "posterior_danger_sum", "posterior sum")
        a1.set_xlabel("w")
        a1.set_ylabel("danger sum per UAV")
        a1.legend()
        _errorbars(a2, xs, cells, "time_ratio", "time ratio")
        a2.set_xlabel("w")
        a2.set_ylabel("length / L_min")
        fig.suptitle("danger and time ratio against w")
        _save(fig, out / "danger_time_vs_w.png")
        made.append("danger_time_vs_w.png")
    lethal = [r for r in fixed if r["lethal"]]
    if len({r["w"] for r in lethal}) >= 2:
        cells = sorted(group_by(lethal, ["w"]), key=lambda c: c.levels["w"])
        fig, ax = plt.subplots(figsize=(5, 3.6))
        _errorbars(ax, [c.levels["w"] for c in cells], cells, "survived", "survival")
        ax.set_xlabel("w")
        ax.set_ylabel("survival rate")
        ax.set_title("survival against w (lethal mode)")
        _save(fig, out / "survival_vs_w.png")
        made.append("survival_vs_w.png")
    return made


def _pareto(records: Sequence[dict[str, Any]], out: Path) -> list[str]:
    import matplotlib.pyplot as plt

    cols = [c for c in ("planner", "criterion", "cost") if len({r[c] for r in records}) > 1
            or c == "planner"]
    cells = group_by([r for r in records if not r["lethal"]] or records, cols)
    if len(cells) < 2:
        return []
    pts = [(c.stats["distance_m"][0], c.stats["posterior_danger_sum"][0],
            " ".join(str(c.levels[k]) for k in cols)) for c in cells]
    front: list[tuple[float, float, str]] = []
    for x, y, lab in sorted(pts):
        if not front or y < front[-1][1]:
            front.append((x, y, lab))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.scatter([p[0] for p in pts], [p[1] for p in pts], color="grey")
    ax.plot([p[0] for p in front], [p[1] for p in front], "-o", color="tab:red",
            label="Pareto front")
    for x, y, lab in pts:
        ax.annotate(lab, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("mean distance per UAV (m)")
    ax.set_ylabel("mean posterior danger sum")
    ax.set_title("danger against length")
    ax.legend()
    _save(fig, out / "pareto.png")
    return ["pareto.png"]


def _comms(records: Sequence[dict[str, Any]], out: Path) -> list[str]:
    import matplotlib.pyplot as plt

    names = {"comm_range_m": "comm range (m)", "comm_latency_s": "latency (s)"}
    axes_for = [c for c in names if len({r[c] for r in records}) > 1]
    if not axes_for:
        return []
    fig, axes = plt.subplots(1, len(axes_for), figsize=(5.5 * len(axes_for), 3.8),
                             squeeze=False)
    for ax, col in zip(axes[0], axes_for, strict=True):
        other = [c for c in axes_for if c != col]
        # one line per level of the other link factor (or per planner mode)
        line_col = other[0] if other else "planner"
        levels = sorted({r[line_col] for r in records}, key=lambda v: (str(type(v)), v))
        xs_all = sorted({r[col] for r in records})
        finite = [x for x in xs_all if not math.isinf(x)]
        top = max(finite) * 1.5 if finite and max(finite) > 0 else 1.0
        pos = {x: (top if math.isinf(x) else x) for x in xs_all}
        for level in levels:
            sub = [r for r in records if r[line_col] == level]
            cells = sorted(group_by(sub, [col]), key=lambda c: c.levels[col])
            label = level if line_col == "planner" else f"{names[line_col]} {level:g}"
            _errorbars(ax, [pos[c.levels[col]] for c in cells], cells,
                       "posterior_danger_sum", str(label))
        ax.set_xticks([pos[x] for x in xs_all],
                      ["inf" if math.isinf(x) else f"{x:g}" for x in xs_all])
        ax.set_xlabel(names[col])
        ax.set_ylabel("mean posterior danger sum")
        ax.legend(fontsize=7)
    fig.suptitle("effect of the swarm link")
    _save(fig, out / "comms.png")
    return ["comms.png"]


def write_plots(records: Sequence[dict[str, Any]], out: Path) -> list[str]:
    """Draw what the records support into `out`; returns the file names written."""
    import matplotlib

    matplotlib.use("Agg")
    return _vs_w(records, out) + _pareto(records, out) + _comms(records, out)
