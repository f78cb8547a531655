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
class ChangeRecord:
    """One change of the planner settings at this agent and what it did
    (docs/parameters.md)."""

    t_wall: float                 # when the agent took it (time.time())
    t_s: float                    # seconds since the agent started
    source: str                   # "gcs" or "fleet from agent N"
    fleet: bool
    description: str              # "w 0.5 -> 0.2"
    path_before: float | None = None
    path_after: float | None = None
    danger_before: float | None = None
    danger_after: float | None = None
    plan_ms: float = 0.0
    upload_ms: float = 0.0
    uploaded: bool = False
    mission: int = 0              # the mission count after the change's upload
    set_to_upload_s: float | None = None   # taken -> uploaded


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
    changes: list[ChangeRecord] = field(default_factory=list)
    uploads: int = 0
    upload_failures: int = 0
    vehicle_restarts: int = 0
    belief_state: list[list[int]] = field(default_factory=list)


__all__ = ["AgentReport", "ChangeRecord", "ReplanRecord"]
