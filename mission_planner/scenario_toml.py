"""Scenario -> TOML text that `scenario.load_scenario` reads back to the same scenario.

Used by `mavplan generate` to write a generated habitat out; every field of
docs/scenario.md is written, so that nothing falls back to a default that might change.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from mission_planner.scenario import Cell, Scenario

__all__ = ["scenario_to_toml"]


def _v(x: object) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, int):
        return str(x)
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"cannot write {x!r}")


def _cells(cells: Iterable[Cell]) -> str:
    return "[" + ", ".join(f"[{x}, {y}]" for x, y in cells) + "]"


def scenario_to_toml(scenario: Scenario, comment: str = "") -> str:
    """The scenario as a TOML document (docs/scenario.md)."""
    s = scenario
    out: list[str] = [f"# {line}" for line in comment.splitlines()]
    out.append(f"name = {_v(s.name)}")
    g = s.grid
    out += ["", "[grid]", f"nx = {g.nx}", f"ny = {g.ny}", f"cell_size_m = {_v(g.cell_size_m)}",
            f"origin_lat = {_v(g.origin_lat)}", f"origin_lon = {_v(g.origin_lon)}",
            f"heading_deg = {_v(g.heading_deg)}"]
    t = s.threat
    agents = ", ".join(f"[{x}, {y}]" if fs == t.firing_strength else f"[{x}, {y}, {fs!r}]"
                       for (x, y), fs in zip(t.agents, t.agent_strengths, strict=True))
    out += ["", "[threat]", f"n_hostile = {t.n_hostile}",
            f"firing_strength = {_v(t.firing_strength)}", f"k_o = {_v(t.k_o)}",
            f"k_n1 = {_v(t.k_n1)}", f"k_n2 = {_v(t.k_n2)}", f"agents = [{agents}]"]
    out += ["", "[intel]", f"occupied = {_cells(s.intel.occupied)}",
            f"empty = {_cells(s.intel.empty)}"]
    p = s.planner
    out += ["", "[planner]"]
    if p.w is not None:
        out.append(f"w = {_v(p.w)}")
    if p.bound is not None:
        out.append(f"bound = {_v(p.bound)}")
    out += [f"w_step = {_v(p.w_step)}", f"criterion = {_v(p.criterion)}",
            f"psi = {_v(p.psi) if p.psi is not None else _v('auto')}", f"cost = {_v(p.cost)}"]
    for ch in s.schedule:  # docs/model.md#planner-changes
        out += ["", "[[planner.change]]", f"t_s = {_v(float(ch.t_s or 0.0))}"]
        if ch.uav is not None:
            out.append(f"uav = {ch.uav}")
        out += [f"{k} = {_v(float(v) if isinstance(v, int | float) else v)}"
                for k, v in ch.settings().items()]
    f = s.fleet
    out += ["", "[fleet]", f"altitude_m = {_v(f.altitude_m)}", f"speed_mps = {_v(f.speed_mps)}",
            f"ending = {_v(f.ending)}", f"max_leg_m = {_v(f.max_leg_m)}"]
    for u in f.uavs:
        out += ["", "[[fleet.uav]]", f"id = {u.id}", f"start = [{u.start[0]}, {u.start[1]}]",
                f"goal = [{u.goal[0]}, {u.goal[1]}]", f"speed_mps = {_v(u.speed_mps)}"]
    gf = s.geofence
    out += ["", "[geofence]", f"enabled = {_v(gf.enabled)}", f"n1_ring = {_v(gf.n1_ring)}",
            f"inclusion = {_v(gf.inclusion)}", f"action = {_v(gf.action)}"]
    se = s.sensor
    out += ["", "[sensor]", f"false_positive = {_v(se.false_positive)}",
            f"false_negative = {_v(se.false_negative)}"]
    if s.comms is not None:
        c = s.comms
        rng = _v("inf") if math.isinf(c.range_m) else _v(c.range_m)
        out += ["", "[comms]", f"range_m = {rng}", f"relay = {_v(c.relay)}",
                f"latency_s = {_v(c.latency_s)}", f"loss = {_v(c.loss)}",
                f"recovery = {_v(c.recovery)}", f"retry_s = {_v(c.retry_s)}"]
    return "\n".join(out) + "\n"
