"""What one agent reports at the end of a run: the values the runner turns into the
report file (docs/loop.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

from mission_planner.metrics import Flight


@dataclass
class ReplanRecord:
    trigger: str
    t_wall: float
    plan_ms: float
    upload_ms: float
    latency_ms: float
    w: float
    budget_left: float | None
    uploaded: bool


@dataclass
class AgentReport:
    uav_id: int
    sysid: int
    flight: Flight
    done: bool = False
    lost: bool = False
    error: str = ""
    autopilot: str = ""
    sensor: str = ""
    replans: list[ReplanRecord] = field(default_factory=list)
    uploads: int = 0
    upload_failures: int = 0
    belief_state: list[list[int]] = field(default_factory=list)


__all__ = ["AgentReport", "ReplanRecord"]
