"""What a vehicle senses on the way, and what it reports: the cell sensor fed with the
physics state, the TUNNEL observation messages, and in lethal mode the shooter
(docs/model.md#sensing, docs/model.md#lethal-mode, docs/protocol.md)."""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.observations import (
    PAYLOAD_TYPE_OBSERVATION,
    Observation,
    encode_observation,
    tunnel_payload,
)
from mission_planner.sensing import CellSensor, Reading
from sitl.sensors import Shooter

if TYPE_CHECKING:
    from sitl.vehicle import Vehicle

__all__ = ["Sensing"]

log = logging.getLogger(__name__)
M = mavlink


class Sensing:
    """One vehicle's sensor reports: `obs_seq` counts them, `observations` keeps them."""

    def __init__(self, v: Vehicle) -> None:
        self.v = v
        sc, opts = v.scenario, v.opts
        self.sensor = CellSensor(sc, v.sysid, opts.seed)
        self.shooter = Shooter(sc, v.sysid, opts.seed, opts.lethal)
        self.cell_m = sc.grid.cell_size_m
        self.obs_seq = 0
        self.observations: list[Observation] = []
        self.last_report_time = 0.0

    def sense(self, now: float) -> bool:
        """Feed the position to the sensor; True if a cell was reported."""
        v = self.v
        nav = v.nav
        if not v.alive:
            return False
        before = self.obs_seq
        if not (nav.armed and nav.started and not nav.goal_reached):
            self._report_all(self.sensor.stop())  # e.g. the goal, sensed just before it
            return self.obs_seq != before
        s = self.cell_m
        st = nav.st
        self._report_all(self.sensor.sample(now, st.x / s, st.y / s, st.vx / s, st.vy / s))
        return self.obs_seq != before

    def sense_goal(self, seq: int, now: float) -> None:
        """The goal waypoint was reached (within its acceptance radius, which a quad or a
        plane may keep farther than a quarter cell): the goal cell is sensed then at the
        latest, as a UAV senses at its goal (docs/model.md#sensing)."""
        n = self.v.nav.items[seq]
        s = self.cell_m
        self._report_all(self.sensor.goal((math.floor(n.x / s), math.floor(n.y / s)), now))

    def _report_all(self, readings: list[Reading]) -> None:
        for r in readings:
            if self.v.alive:
                self._report(r)

    def _report(self, r: Reading) -> None:
        v = self.v
        cell, t = r.cell, r.time_s
        obs = Observation(v.sysid, self.obs_seq, int(round(t * 1000)) & 0xFFFFFFFF, r.cells)
        self.obs_seq += 1
        self.observations.append(obs)
        v.stats.sensed_cells.append(cell)
        self.last_report_time = t
        if v.opts.sensor:
            payload = encode_observation(obs)
            v.send_msg(M.MAVLink_tunnel_message(0, 0, PAYLOAD_TYPE_OBSERVATION, len(payload),
                                                tunnel_payload(payload)))
            v.stats.observations_sent += 1
        if cell != v.uav.start and self.shooter.shot_down(cell):
            v.shot_down(cell)
            log.info("sys %d shot down over cell %s at t=%.2f s", v.sysid, cell, t)
