"""A change of the planner's settings in flight (docs/model.md#planner-changes).

One `PlannerChange` is what a scheduled `[[planner.change]]` of a scenario or a ground
station's parameter write asks for: a few settings, the rest unchanged, for one UAV or the
whole fleet. Applying it gives the new `PlannerConfig`; the UAVs it touches replan at once,
with the remaining budget of `remaining_budget` under the new bound.

The knob and the mode, so that the parameters `MP_W` and `MP_BOUND` map onto a change:
- `w >= 0` flies that fixed w (fixed mode, the bound is dropped);
- `w = -1` means "use the bound": bound mode, with `bound` if the change sets one, else
  the bound in force (a change to -1 with no bound anywhere is refused);
- `bound >= 1` selects bound mode with that bound; `bound = 0` means "no bound": fixed
  mode at the w in force (1 when none was set);
- a change may not set both `w >= 0` and `bound >= 1` (which one would win?).
In force, `MP_W` reads `w` in fixed mode and -1 in bound mode, `MP_BOUND` reads the bound
in bound mode and 0 in fixed mode (`knob_values`). `psi = 0` means "auto".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from mission_planner.errors import InputError
from mission_planner.scenario import COST_MODES, CRITERIA, PlannerConfig

__all__ = ["USE_BOUND", "NO_BOUND", "AUTO_PSI", "CHANGE_FIELDS", "PlannerChange",
           "PlannerChangeError", "apply_change", "describe_change", "knob_values",
           "remaining_budget"]

USE_BOUND = -1.0  # w = -1: fly the bound
NO_BOUND = 0.0    # bound = 0: no bound, fly a fixed w
AUTO_PSI = 0.0    # psi = 0: the automatic psi (docs/model.md#psi)
CHANGE_FIELDS = ("w", "bound", "criterion", "psi", "w_step", "cost")
MAX_UAV_ID = 250


class PlannerChangeError(InputError):
    """A change that cannot be applied as written; `field` names the setting at fault."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


def _number(name: str, v: object, lo: float, hi: float | None = None,
            lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise PlannerChangeError(name, f"must be a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise PlannerChangeError(name, f"must be finite, got {v!r}")
    if (f <= lo if lo_open else f < lo) or (hi is not None and f > hi):
        if hi is None:
            raise PlannerChangeError(name, f"must be >= {lo:g}, got {f:g}")
        rng = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
        raise PlannerChangeError(name, f"must be within {rng}, got {f:g}")
    return f


@dataclass(frozen=True)
class PlannerChange:
    """Settings to change at `t_s` (seconds after take-off; None: now) for UAV `uav`
    (None: the whole fleet). A field left None is unchanged. Invalid values raise
    PlannerChangeError naming the field."""

    t_s: float | None = None
    uav: int | None = None
    w: float | None = None
    bound: float | None = None
    criterion: str | None = None
    psi: float | None = None
    w_step: float | None = None
    cost: str | None = None

    def __post_init__(self) -> None:
        if self.t_s is not None:
            _number("t_s", self.t_s, 0.0)
        if self.uav is not None and (isinstance(self.uav, bool) or not isinstance(self.uav, int)
                                     or not 1 <= self.uav <= MAX_UAV_ID):
            raise PlannerChangeError("uav", f"must be a UAV id 1..{MAX_UAV_ID}, got {self.uav!r}")
        if self.w is not None and _number("w", self.w, -math.inf) != USE_BOUND \
                and not 0.0 <= self.w <= 1.0:
            raise PlannerChangeError("w", f"must be within [0, 1], or -1 to use the bound,"
                                          f" got {self.w:g}")
        if self.bound is not None and _number("bound", self.bound, -math.inf) != NO_BOUND \
                and self.bound < 1.0:
            raise PlannerChangeError("bound", f"must be >= 1, or 0 for no bound,"
                                              f" got {self.bound:g}")
        if self.w is not None and self.w >= 0.0 and self.bound is not None and self.bound >= 1.0:
            raise PlannerChangeError("bound", "cannot be set with a fixed w (w >= 0 flies"
                                              " that w; set w = -1 to fly the bound)")
        for name, choices in (("criterion", CRITERIA), ("cost", COST_MODES)):
            v = getattr(self, name)
            if v is not None and v not in choices:
                raise PlannerChangeError(name, f"must be one of {', '.join(choices)}, got {v!r}")
        if self.psi is not None:
            _number("psi", self.psi, 0.0)
        if self.w_step is not None:
            _number("w_step", self.w_step, 0.0, 1.0, lo_open=True)
        if not self.settings():
            raise PlannerChangeError("change", "sets nothing (give any of "
                                               f"{', '.join(CHANGE_FIELDS)})")

    def settings(self) -> dict[str, float | str]:
        """The settings this change sets, by field name."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name in CHANGE_FIELDS and getattr(self, f.name) is not None}

    def applies_to(self, uav_id: int) -> bool:
        return self.uav is None or self.uav == uav_id


def apply_change(config: PlannerConfig, change: PlannerChange) -> PlannerConfig:
    """The planner settings after `change` (module docstring: the w / bound rule).

    Parameters
    ----------
    config : the settings in force.
    change : the settings to change.

    Returns
    -------
    A new PlannerConfig; `config` is unchanged.

    Raises
    ------
    PlannerChangeError : w = -1 with no bound in force or in the change.
    """
    w, bound = config.w, config.bound
    if change.w is not None and change.w >= 0.0:
        w, bound = change.w, None
    elif change.w == USE_BOUND:
        if change.bound is None or change.bound == NO_BOUND:
            if bound is None:
                raise PlannerChangeError("w", "-1 (use the bound) needs a bound, and none is"
                                              " in force: set bound too")
        else:
            bound = change.bound
        w = None
    elif change.bound is not None:
        # bound 0: fixed mode at the w in force (PlannerConfig.fixed_w)
        bound = None if change.bound == NO_BOUND else change.bound
    out = replace(config, w=w, bound=bound)
    if change.criterion is not None:
        out = replace(out, criterion=change.criterion)
    if change.cost is not None:
        out = replace(out, cost=change.cost)
    if change.w_step is not None:
        out = replace(out, w_step=change.w_step)
    if change.psi is not None:
        out = replace(out, psi=None if change.psi == AUTO_PSI else change.psi)
    return out


def knob_values(config: PlannerConfig) -> dict[str, float]:
    """`w` and `bound` as a ground station reads them: w = -1 in bound mode, bound = 0 in
    fixed mode, psi = 0 when automatic."""
    return {"w": USE_BOUND if config.mode == "bound" else config.fixed_w,
            "bound": config.bound if config.bound is not None else NO_BOUND,
            "psi": config.psi if config.psi is not None else AUTO_PSI}


def _knob(c: PlannerConfig) -> str:
    return f"bound {c.bound:g}" if c.bound is not None else f"w {c.fixed_w:g}"


def describe_change(before: PlannerConfig, after: PlannerConfig) -> str:
    """What a change did, in one line: "w 0.5 -> 0.2", "w 1 -> bound 1.3, criterion risk ->
    distance"; "no change" when nothing differs."""
    parts: list[str] = []
    old, new = _knob(before), _knob(after)
    if old != new:
        same_kind = old.split(" ")[0] == new.split(" ")[0]
        parts.append(f"{old} -> {new.split(' ')[1]}" if same_kind else f"{old} -> {new}")
    for name in ("criterion", "cost", "w_step"):
        x, y = getattr(before, name), getattr(after, name)
        if x != y:
            parts.append(f"{name} {x if isinstance(x, str) else format(x, 'g')} -> "
                         f"{y if isinstance(y, str) else format(y, 'g')}")
    if before.psi != after.psi:
        parts.append("psi " + " -> ".join("auto" if p is None else f"{p:g}"
                                          for p in (before.psi, after.psi)))
    return ", ".join(parts) or "no change"


def remaining_budget(bound: float | None, trip_l_min: float, flown: float) -> float | None:
    """The length (cell units) a replan may still use: `bound * L_min - flown`, None
    without a bound (docs/model.md#budget).

    The bound is on the whole trip, also after it changes in flight: the length already
    flown counts against the new bound. A new bound tighter than what is flown plus the
    octile distance still to go admits no path; the searches then take the shortest path
    (docs/model.md#planner-changes).

    Parameters
    ----------
    bound : the bound in force (None: fixed-w mode).
    trip_l_min : the octile distance of the whole trip, start to goal.
    flown : the length flown so far, with the edge being flown counted.

    Returns
    -------
    The budget, or None in fixed-w mode.
    """
    if bound is None:
        return None
    # imported here: the scenario loader (hence the SITL fixtures) must not pull in numba
    from mission_planner.sweep import budget_for

    return budget_for(bound, trip_l_min, flown)
