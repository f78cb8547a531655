"""PNG figures in the style of the paper's Figures 2 and 3.

Cells are coloured by their ring around the true agents (O red, N1 magenta, N2 yellow,
others grey) and each UAV's path is drawn over them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from mission_planner.habitat import RING_N1, RING_N2
from mission_planner.scenario import Cell, Scenario

RING_COLOURS = {0: "#bdbdbd", 1: "#f2e34c", 2: "#d04fd0", 3: "#d62728"}  # grey N2 N1 O


def ring_map(scenario: Scenario) -> np.ndarray:
    """0 other, 1 N2, 2 N1, 3 O; the nearest ring wins."""
    g = scenario.grid
    rings = np.zeros((g.ny, g.nx), dtype=np.int8)
    for level, offsets in ((1, RING_N2), (2, RING_N1)):
        for ax, ay in scenario.threat.agents:
            for dx, dy in offsets:
                x, y = ax + dx, ay + dy
                if 0 <= x < g.nx and 0 <= y < g.ny:
                    rings[y, x] = max(rings[y, x], level)
    for ax, ay in scenario.threat.agents:
        rings[ay, ax] = 3
    return rings


def changes_title(changes: Iterable[tuple[float, str]]) -> str:
    """", then at 85 s w 1 -> 0" for each distinct (t_s, effect) of a run's changes."""
    return "".join(f", then at {t:g} s {e}" for t, e in sorted(set(changes)))


def draw_paths(scenario: Scenario, paths: Mapping[int, Sequence[Cell]], title: str,
               out: Path, marks: Sequence[tuple[Cell, str]] = ()) -> Path:
    """The paths over the rings; `marks` are (cell, label) pairs drawn as white diamonds,
    e.g. where a planner change took effect (docs/model.md#planner-changes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    g = scenario.grid
    rings = ring_map(scenario)
    cmap = ListedColormap([RING_COLOURS[i] for i in range(4)])
    aspect = g.ny / g.nx
    fig, ax = plt.subplots(figsize=(8, max(3.0, 8 * aspect)), dpi=110)
    ax.imshow(rings, origin="lower", cmap=cmap, vmin=0, vmax=3, interpolation="nearest",
              extent=(0, g.nx, 0, g.ny))
    if g.nx <= 120:  # cell borders: two line collections (minor ticks cost an artist each)
        ax.vlines(np.arange(0, g.nx + 1), 0, g.ny, colors="white", linewidth=0.3)
        ax.hlines(np.arange(0, g.ny + 1), 0, g.nx, colors="white", linewidth=0.3)
    colours = plt.get_cmap("tab10")
    for k, (uid, path) in enumerate(sorted(paths.items())):
        arr = np.asarray(path, dtype=float).reshape(-1, 2) + 0.5
        ax.plot(arr[:, 0], arr[:, 1], "-", color=colours(k % 10), linewidth=1.6,
                label=f"UAV {uid}")
        ax.plot(arr[0, 0], arr[0, 1], "o", color=colours(k % 10), markersize=4)
        ax.plot(arr[-1, 0], arr[-1, 1], "*", color="black", markersize=8)
    for k, ((x, y), label) in enumerate(marks):
        ax.plot(x + 0.5, y + 0.5, "D", markerfacecolor="white", markeredgecolor="black",
                markersize=7, zorder=5, label=label if k == 0 else None)
    ax.set_xlim(0, g.nx)
    ax.set_ylim(0, g.ny)
    ax.set_title(title)
    ax.set_xlabel("x (cells, east)")
    ax.set_ylabel("y (cells, north)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(out)
    return out
