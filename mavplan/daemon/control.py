"""Parametric control of one agent: its MP_* parameters on the ground link and the
fleet-wide settings on the swarm (docs/parameters.md).

The part of the agent that a ground station talks to. It answers the parameter protocol
(planner_params), decides which changes stay with this UAV and which are shared
(fleet_settings), and tells the ground station what a change did. It never plans: the
agent takes the `SettingsChange`s it returns, replans and uploads, then calls `announce`
with the effect. No sockets of its own: it sends on the agent's ground component and
returns the swarm payloads to send.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

from mavlink_bridge import planner_share
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.planner_share import SharedSettings
from mavplan.daemon.fleet_settings import FleetSettings
from mavplan.daemon.ground import GroundComponent
from mavplan.daemon.planner_params import PlannerParams
from mission_planner.planner_change import describe_change
from mission_planner.scenario import PlannerConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SettingsChange:
    """Planner settings that changed at this agent, and where the change came from."""

    before: PlannerConfig
    after: PlannerConfig
    source: str
    """"gcs" (a PARAM_SET to this agent) or "fleet from UAV <id>" (shared by a peer)."""
    fleet: bool
    """Shared with (or received from) the fleet, rather than for this UAV only."""
    t_wall: float

    @property
    def description(self) -> str:
        return describe_change(self.before, self.after)


@dataclass(frozen=True)
class ChangeEffect:
    """What a change did to one UAV's plan: remaining length (cells) and danger sum, the
    plan before (old settings) and after (new settings), from the same cell."""

    path_before: float
    path_after: float
    danger_before: float
    danger_after: float

    def text(self) -> str:
        return (f"path {self.path_before:.1f} -> {self.path_after:.1f} cells, "
                f"danger {self.danger_before:.2f} -> {self.danger_after:.2f}")


def status_line(uav_id: int, change: SettingsChange, effect: ChangeEffect | None) -> str:
    """"UAV 3: w 0.5 -> 0.2, path 41.3 -> 44.6 cells, danger 1.71 -> 0.93"."""
    text = f"UAV {uav_id}: {change.description}"
    return text if effect is None else f"{text}, {effect.text()}"


class PlannerControl:
    """The MP_* parameters and fleet settings of one agent.

    Parameters
    ----------
    agent_id
        The agent's swarm id (stamps its fleet changes).
    uav_id
        For the texts to the ground station.
    config
        The settings at start.
    component
        The agent's identity on the ground link, or None without --gcs.
    """

    def __init__(self, agent_id: int, uav_id: int, config: PlannerConfig,
                 component: GroundComponent | None = None) -> None:
        self.agent_id = agent_id
        self.uav_id = uav_id
        self.component = component
        self.params = PlannerParams(config)
        self.fleet = FleetSettings(agent_id, config)
        self.scope_changed = False
        """MP_SCOPE changed since the caller last persisted `record()`."""

    @property
    def config(self) -> PlannerConfig:
        return self.fleet.config

    def attach_vehicle(self, sysid: int, flavour: str) -> None:
        """Speak as component 191 of the vehicle's system, with the parameter encoding a
        ground station expects of that autopilot (mavlink_bridge.params)."""
        self.params.encoding = "c_cast" if flavour == "ardupilot" else "bytewise"
        if self.component is not None and self.component.system_id != sysid:
            self.component.set_system_id(sysid)

    def _send(self, values: list[Any]) -> None:
        if self.component is None:
            return
        for v in values:
            self.component.send("param_value_send", v.param_id.encode("ascii"),
                                v.param_value, v.param_type, v.param_count, v.param_index)

    def poll(self) -> tuple[list[SettingsChange], list[SharedSettings]]:
        """Answer what the ground station sent since the last poll: the changes to fly,
        and the fleet changes to share over the swarm."""
        if self.component is None:
            return [], []
        changes: list[SettingsChange] = []
        shares: list[SharedSettings] = []
        for msg in self.component.poll():
            out = self.params.handle(msg)
            self._send(out.values)
            for text in out.texts:
                self.component.statustext(f"UAV {self.uav_id}: {text}",
                                          mavlink.MAV_SEVERITY_WARNING)
            if out.rejected:
                log.info("UAV %d: PARAM_SET rejected: %s", self.uav_id, out.rejected)
            for name, old, new in out.changed:
                log.info("UAV %d: %s %g -> %g", self.uav_id, name, old, new)
            if out.after is None or out.before is None:
                if out.changed:   # MP_SCOPE: no new settings, but kept across a restart
                    self.scope_changed = True
                continue
            if out.fleet:
                shares.append(self.fleet.fleet(out.after))
            else:
                self.fleet.local(out.after)
            changes.append(SettingsChange(out.before, out.after, "gcs", out.fleet, time.time()))
        return changes, shares

    def on_shared(self, payload: bytes) -> SettingsChange | None:
        """A peer's fleet change (a TUNNEL payload): the change to fly, if it is later than
        what this agent holds and changes anything."""
        try:
            s = planner_share.decode(payload, self.config)
        except planner_share.PlannerShareDecodeError as exc:
            log.debug("UAV %d: %s", self.uav_id, exc)
            return None
        before = self.config
        after = self.fleet.on_shared(s)
        if after is None:
            return None
        self._send(self.params.adopt(after))
        return SettingsChange(before, after, f"fleet from agent {s.origin}", True, time.time())

    def follow(self, config: PlannerConfig) -> None:
        """Settings changed by another part of the agent (the scenario's schedule): the
        parameters read them, ground stations hear of what moved, and a later PARAM_SET
        applies on top of them. Not shared: every agent follows its own schedule."""
        if config != self.config:
            self.fleet.local(config)
            self._send(self.params.adopt(config))

    def resend_due(self, now: float) -> SharedSettings | None:
        return self.fleet.resend_due(now)

    def announce(self, text: str) -> None:
        """A STATUSTEXT to the ground station (e.g. `status_line`)."""
        if self.component is not None:
            self.component.statustext(text, mavlink.MAV_SEVERITY_NOTICE)

    def record(self) -> dict[str, Any]:
        """The state-log record of the settings in force (and MP_SCOPE)."""
        return {**self.fleet.record(), "scope": self.params.scope}

    def restore(self, rec: dict[str, Any]) -> None:
        self.fleet.restore(rec)
        self.params.adopt(self.fleet.config)
        if rec.get("scope") in (0, 1):
            self.params.server.set_local("MP_SCOPE", float(rec["scope"]))


__all__ = ["ChangeEffect", "PlannerControl", "SettingsChange", "status_line"]
