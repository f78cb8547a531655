"""The planner settings shared over the swarm: one TUNNEL payload, versioned.

Why: a fleet-wide change made at one agent (a ground station's PARAM_SET with MP_SCOPE = 1,
docs/parameters.md) must reach every agent, and the latest change must win everywhere, also
when payloads are lost, resent or reordered, and after a restart. So the payload carries the
whole settings, not a difference, with a stamp: a Lamport counter (one more than the
highest stamp the changing agent has seen) and the agent id to break ties. A receiver takes
the settings when (stamp, origin) is greater than what it holds; agents resend what they
hold periodically. Applying the same payload twice, or an old one late, changes nothing.

Layout (little endian, 24 bytes), TUNNEL payload_type 32812 (local range, docs/protocol.md):

    off size field
    0   1    version    (1)
    1   1    origin     agent id that made the change (1..255)
    2   4    stamp      u32 Lamport counter, >= 1
    6   4    w          f32, -1 = fly the bound
    10  4    bound      f32, 0 = none
    14  4    psi        f32, 0 = automatic
    18  4    w_step     f32
    22  1    criterion  0 risk, 1 distance
    23  1    cost       0 linear, 1 survival
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from mission_planner.planner_change import PlannerChange, PlannerChangeError, apply_change
from mission_planner.scenario import COST_MODES, CRITERIA, PlannerConfig

PAYLOAD_TYPE_PLANNER = 32812
VERSION = 1
_LAYOUT = struct.Struct("<BBIffffBB")
SIZE = _LAYOUT.size


class PlannerShareDecodeError(ValueError):
    pass


@dataclass(frozen=True)
class SharedSettings:
    """Settings in force fleet-wide since the change stamped (stamp, origin)."""

    stamp: int
    origin: int
    config: PlannerConfig

    @property
    def key(self) -> tuple[int, int]:
        """Total order of changes: the greater key is the later change."""
        return (self.stamp, self.origin)


def _f32(v: float) -> float:
    return float(f"{struct.unpack('<f', struct.pack('<f', v))[0]:.7g}")


def encode(s: SharedSettings) -> bytes:
    """The payload of `s` (see module docstring)."""
    c = s.config
    w = -1.0 if c.bound is not None else c.fixed_w
    return _LAYOUT.pack(VERSION, s.origin, s.stamp, w, c.bound or 0.0, c.psi or 0.0,
                        c.w_step, CRITERIA.index(c.criterion), COST_MODES.index(c.cost))


def decode(payload: bytes, base: PlannerConfig) -> SharedSettings:
    """The settings in `payload`; fields that do not travel (the search) come from `base`.

    Raises
    ------
    PlannerShareDecodeError
        Anything that is not exactly a valid payload.
    """
    data = bytes(payload)
    if len(data) != SIZE or data[0] != VERSION:
        raise PlannerShareDecodeError(f"planner payload: {len(data)} bytes or bad version")
    _, origin, stamp, w, bound, psi, w_step, crit, cost = _LAYOUT.unpack(data)
    if not (1 <= origin <= 255 and stamp >= 1 and crit < len(CRITERIA)
            and cost < len(COST_MODES)):
        raise PlannerShareDecodeError("planner payload: origin, stamp or enum out of range")
    if not all(math.isfinite(x) for x in (w, bound, psi, w_step)):
        raise PlannerShareDecodeError("planner payload: a value is not finite")
    w, bound, psi, w_step = (_f32(x) for x in (w, bound, psi, w_step))
    if w < 0 and bound == 0:
        raise PlannerShareDecodeError("planner payload: w -1 (the bound) without a bound")
    try:
        change = (PlannerChange(w=-1.0, bound=bound) if w < 0 else PlannerChange(w=w))
        config = apply_change(PlannerConfig(bound=1.0, search=base.search), change)
        config = apply_change(config, PlannerChange(psi=psi, w_step=w_step,
                                                    criterion=CRITERIA[crit],
                                                    cost=COST_MODES[cost]))
    except PlannerChangeError as exc:
        raise PlannerShareDecodeError(f"planner payload: {exc}") from None
    return SharedSettings(stamp, origin, config)


__all__ = ["PAYLOAD_TYPE_PLANNER", "SIZE", "PlannerShareDecodeError", "SharedSettings",
           "decode", "encode"]
