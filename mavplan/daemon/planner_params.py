"""The MP_* parameters of one agent: the planner's settings as MAVLink parameters.

Why: an operator turns the method's knob (w, or the time bound) from a ground station
while the fleet flies (docs/parameters.md). This module holds the table (names, types,
ranges), reads the values off the planner settings in force, and turns an accepted
PARAM_SET into a `PlannerChange` (mission_planner.planner_change), whose rule decides the
mode: MP_W >= 0 flies that w, MP_W = -1 or MP_BOUND >= 1 flies the bound, MP_BOUND = 0
drops it. A set the rule refuses (MP_W = -1 with no bound) is rejected like a value out of
range. MP_SCOPE is the agent's own: whether a change made here is shared with the fleet.
No sockets; the agent sends what `handle` returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge.params import INT32, REAL32, ParamChange, ParamServer, ParamSpec, ParamValue
from mission_planner.planner_change import (
    PlannerChange,
    PlannerChangeError,
    apply_change,
    knob_values,
)
from mission_planner.scenario import COST_MODES, CRITERIA, PlannerConfig

SCOPE_VEHICLE = 0
SCOPE_FLEET = 1
PARAM_SCOPE = "MP_SCOPE"

# parameter name -> PlannerChange field
PLANNER_PARAMS = {"MP_W": "w", "MP_BOUND": "bound", "MP_CRIT": "criterion", "MP_PSI": "psi",
                  "MP_WSTEP": "w_step", "MP_COST": "cost"}
_ENUMS = {"MP_CRIT": CRITERIA, "MP_COST": COST_MODES}


def param_specs(config: PlannerConfig, scope: int = SCOPE_FLEET) -> list[ParamSpec]:
    """The MP_* table with the values of `config` as defaults (docs/parameters.md)."""
    v = values_of(config)
    return [
        ParamSpec("MP_W", REAL32, v["MP_W"], 0.0, 1.0,
                  "fixed weight w (1 least danger, 0 shortest); -1 = fly the bound",
                  special=(-1.0,)),
        ParamSpec("MP_BOUND", REAL32, v["MP_BOUND"], 1.0, 100.0,
                  "time bound B: trip length <= B * L_min; 0 = none (fly MP_W)",
                  special=(0.0,)),
        ParamSpec("MP_CRIT", INT32, v["MP_CRIT"], 0, 1,
                  "bound mode picks: 0 least risk, 1 least distance", values=(0, 1)),
        ParamSpec("MP_PSI", REAL32, v["MP_PSI"], 1e-6, 1e6,
                  "distance normaliser psi; 0 = automatic", special=(0.0,)),
        ParamSpec("MP_WSTEP", REAL32, v["MP_WSTEP"], 0.001, 1.0, "w sweep step"),
        ParamSpec("MP_COST", INT32, v["MP_COST"], 0, 1,
                  "edge cost: 0 linear, 1 survival", values=(0, 1)),
        ParamSpec(PARAM_SCOPE, INT32, scope, 0, 1,
                  "a change made here applies to: 0 this UAV, 1 the whole fleet", values=(0, 1)),
    ]


def values_of(config: PlannerConfig) -> dict[str, float]:
    """The parameter values that `config` reads as (MP_SCOPE excluded)."""
    knobs = knob_values(config)
    return {"MP_W": knobs["w"], "MP_BOUND": knobs["bound"],
            "MP_CRIT": float(CRITERIA.index(config.criterion)), "MP_PSI": knobs["psi"],
            "MP_WSTEP": float(config.w_step), "MP_COST": float(COST_MODES.index(config.cost))}


def change_for(name: str, value: float, uav: int | None = None) -> PlannerChange:
    """The PlannerChange that setting parameter `name` to `value` asks for.

    Raises
    ------
    KeyError
        `name` is not a planner parameter.
    PlannerChangeError
        A value the change does not accept.
    """
    key = PLANNER_PARAMS[name]
    arg: Any = _ENUMS[name][int(value)] if name in _ENUMS else float(value)
    return PlannerChange(uav=uav, **{key: arg})


@dataclass
class ParamOutcome:
    """What one ground message asks for: the messages to send, and the change (if any)."""

    values: list[ParamValue] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    change: PlannerChange | None = None
    before: PlannerConfig | None = None
    after: PlannerConfig | None = None
    fleet: bool = False
    """The change is to be shared with the fleet (MP_SCOPE = 1)."""
    rejected: str = ""
    changed: list[tuple[str, float, float]] = field(default_factory=list)
    """(name, old, new) of the parameter the message set, if it changed one."""


class PlannerParams:
    """The MP_* parameters of one agent, always equal to the settings in force."""

    def __init__(self, config: PlannerConfig, encoding: str = "bytewise",
                 scope: int = SCOPE_FLEET) -> None:
        self.config = config
        self.server = ParamServer(param_specs(config, scope), encoding, veto=self._veto)

    @property
    def encoding(self) -> str:
        return self.server.encoding

    @encoding.setter
    def encoding(self, value: str) -> None:
        self.server.encoding = value

    @property
    def scope(self) -> int:
        return int(self.server.get(PARAM_SCOPE))

    def _veto(self, ch: ParamChange) -> str | None:
        if ch.name not in PLANNER_PARAMS:
            return None
        try:
            apply_change(self.config, change_for(ch.name, ch.new))
        except PlannerChangeError as exc:
            return exc.reason
        return None

    def handle(self, msg: Any) -> ParamOutcome:
        """Answer one parameter message; an accepted planner parameter yields the change,
        and every parameter it moved (MP_BOUND moves MP_W) is in `values`."""
        reply = self.server.handle(msg)
        out = ParamOutcome(list(reply.values), list(reply.texts), rejected=reply.rejected)
        ch = reply.change
        if ch is not None:
            out.changed.append((ch.name, ch.old, ch.new))
        if ch is None or ch.name not in PLANNER_PARAMS:
            return out
        change = change_for(ch.name, ch.new)
        out.before = self.config
        out.after = apply_change(self.config, change)
        out.change = change
        out.fleet = self.scope == SCOPE_FLEET
        out.values += self.adopt(out.after, skip=ch.name)
        return out

    def adopt(self, config: PlannerConfig, skip: str = "") -> list[ParamValue]:
        """Take settings decided elsewhere (a fleet change, a restore); the PARAM_VALUEs
        of the parameters that moved, to broadcast."""
        self.config = config
        moved: list[ParamValue] = []
        for name, value in values_of(config).items():
            if name == skip or self.server.get(name) == value:
                continue
            moved.append(self.server.set_local(name, value))
        return moved


__all__ = ["PARAM_SCOPE", "PLANNER_PARAMS", "SCOPE_FLEET", "SCOPE_VEHICLE", "ParamOutcome",
           "PlannerParams", "change_for", "param_specs", "values_of"]
