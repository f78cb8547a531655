"""Which planner settings one agent flies, and the fleet-wide change it has adopted. No
sockets.

A change made at this agent for this UAV only (MP_SCOPE = 0) sets the settings here and
nowhere else. A fleet-wide change (MP_SCOPE = 1) is stamped one above the highest stamp
seen (mavlink_bridge.planner_share) and shared; a shared change is adopted when its
(stamp, origin) is greater than the one held, so the latest fleet change wins everywhere
and a resent or late payload changes nothing. The latest fleet change also overrides an
earlier per-vehicle one. Both kinds are state-log records, so a restart with --state flies
what was in force (docs/parameters.md).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from mavlink_bridge.planner_share import SharedSettings
from mission_planner.scenario import PlannerConfig

RESEND_S = 1.0   # the fleet change held is sent again this often (loss, late joiners)


def config_record(config: PlannerConfig) -> dict[str, Any]:
    return {f.name: getattr(config, f.name) for f in fields(PlannerConfig)}


def config_from_record(rec: dict[str, Any]) -> PlannerConfig:
    names = {f.name for f in fields(PlannerConfig)}
    return PlannerConfig(**{k: v for k, v in rec.items() if k in names})


class FleetSettings:
    """The settings in force at one agent and the fleet change it holds."""

    def __init__(self, me: int, config: PlannerConfig) -> None:
        self.me = me
        self.config = config
        self.shared: SharedSettings | None = None
        self.last_sent = -1e18

    @property
    def key(self) -> tuple[int, int]:
        return self.shared.key if self.shared is not None else (0, 0)

    def local(self, config: PlannerConfig) -> None:
        """A change for this UAV only."""
        self.config = config

    def fleet(self, config: PlannerConfig) -> SharedSettings:
        """A fleet-wide change made here: the stamped settings to share."""
        self.shared = SharedSettings(self.key[0] + 1, self.me, config)
        self.config = config
        self.last_sent = -1e18
        return self.shared

    def on_shared(self, s: SharedSettings) -> PlannerConfig | None:
        """A peer's fleet change: the new settings if it is later than the one held."""
        if s.key <= self.key:
            return None
        self.shared = s
        changed = s.config != self.config
        self.config = s.config
        return s.config if changed else None

    def resend_due(self, now: float, period: float = RESEND_S) -> SharedSettings | None:
        """The fleet change to send again now, if one is held and it is time."""
        if self.shared is None or now - self.last_sent < period:
            return None
        self.last_sent = now
        return self.shared

    # ------------------------------------------------------------------ state log

    def record(self) -> dict[str, Any]:
        """The state-log record of what is in force now."""
        rec: dict[str, Any] = {"r": "planner", "cfg": config_record(self.config)}
        if self.shared is not None:
            rec["fleet"] = {"s": self.shared.stamp, "o": self.shared.origin,
                            "cfg": config_record(self.shared.config)}
        return rec

    def restore(self, rec: dict[str, Any]) -> None:
        """Take a record written by `record` (the last one wins)."""
        self.config = config_from_record(rec["cfg"])
        f = rec.get("fleet")
        if f is not None:
            self.shared = SharedSettings(int(f["s"]), int(f["o"]),
                                         config_from_record(f["cfg"]))


__all__ = ["RESEND_S", "FleetSettings", "config_from_record", "config_record"]
