"""The flight of one vehicle from the agent's side: connect, wait until it is ready,
take off with the first mission, follow lockstep steps, and decide when it is done, lost
or failed to start (docs/loop.md).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink
from mavplan.daemon.autopilots import AutopilotAdapter, StartError, adapter_for
from mavplan.daemon.knowledge import Knowledge
from mavplan.daemon.report import AgentReport
from mavplan.daemon.sensors import POSITION_INTERVAL_S, SensorSource
from mavplan.daemon.tracker import PlanTracker
from mavplan.daemon.vehicle import HEARTBEAT_LOST_S, VehicleLink
from mission_planner.geodesy import georef_for
from mission_planner.scenario import Scenario, UavSpec

log = logging.getLogger(__name__)

ATTITUDE_INTERVAL_US = 1_000_000
POSITION_INTERVAL_US = 200_000
# in lockstep the STEPs say where the vehicle is: positions and status once a simulated
# second are plenty (at the PX4 default rates most of a lockstep run's CPU went into
# encoding and parsing telemetry nobody reads)
LOCKSTEP_INTERVAL_US = 1_000_000
LOCKSTEP_SLOWED = (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
VEHICLE_BACK_S = 10.0      # a silent vehicle (restarting?) is taken as lost after this


class FlightLifecycle:
    """Connect, take-off, done/lost checks and start failures of one vehicle.

    Parameters
    ----------
    scenario, spec : Scenario, UavSpec
        The habitat and this vehicle's UAV.
    vehicle : VehicleLink
        The link to the vehicle.
    report : AgentReport
        Where done, lost, error and the autopilot go.
    knowledge, tracker : Knowledge, PlanTracker
        For arrivals whose last reports went missing.
    autopilot : str
        ``auto``, ``px4`` or ``ardupilot`` (see autopilots/).
    lockstep : bool
        Steps (TUNNEL from the SITL) decide done and lost.
    ready_timeout : float
        Seconds to wait for the HEARTBEAT and for the vehicle to be ready.
    pump : callable
        Handles the links for up to the given seconds (the agent's main-loop pass).
    stopped : callable
        True once the agent is asked to stop.
    """

    def __init__(self, scenario: Scenario, spec: UavSpec, vehicle: VehicleLink,
                 report: AgentReport, knowledge: Knowledge, tracker: PlanTracker, *,
                 autopilot: str, lockstep: bool, ready_timeout: float,
                 pump: Callable[[float], None], stopped: Callable[[], bool]) -> None:
        self.scenario = scenario
        self.spec = spec
        self.vehicle = vehicle
        self.report = report
        self.knowledge = knowledge
        self.tracker = tracker
        self.autopilot = autopilot
        self.lockstep = lockstep
        self.ready_timeout = ready_timeout
        self.pump = pump
        self.stopped = stopped
        self.georef = georef_for(scenario.grid)
        self.adapter: AutopilotAdapter | None = None
        self.started = False
        self.step: ls.Step | None = None
        self.log = logging.getLogger(f"{__name__}.uav{spec.id}")
        self._silent_since: float | None = None
        self._boots_seen = 0

    @property
    def flying(self) -> bool:
        """Flying its mission now: from the accepted start (a HEARTBEAT showing the mode
        may come a second later) until it disarms or arrives."""
        st = self.vehicle.state
        return (self.started and not (st.was_armed and not st.armed)
                and not self.report.done and not self.report.lost)

    def grid_position(self) -> tuple[float, float] | None:
        pos = self.vehicle.state.position_e7
        if pos is None:
            return None
        u, v = self.georef.latlon_to_grid(pos[0] / 1e7, pos[1] / 1e7)
        return float(u), float(v)

    def fail(self, reason: str) -> None:
        self.report.error = (f"uav {self.spec.id} (vehicle {self.vehicle.url}, system "
                             f"{self.vehicle.sysid}): {reason}")
        self.log.error("%s", self.report.error)

    def connect(self, sensor: SensorSource) -> bool:
        """Wait for the vehicle's HEARTBEAT, pick its adapter, ask for telemetry."""
        end = time.monotonic() + self.ready_timeout
        while not self.vehicle.state.heard:
            if self.stopped():
                return False
            if time.monotonic() > end:
                self.fail(f"no HEARTBEAT in {self.ready_timeout:g} s")
                return False
            self.pump(0.05)
        self.adapter = adapter_for(self.autopilot, self.vehicle.state)
        self.report.autopilot = self.adapter.flavour
        self.report.sysid = self.vehicle.sysid
        self._boots_seen = self.vehicle.state.boots
        self.ask_for_telemetry(sensor)
        self.log.info("vehicle system %d on %s: %s autopilot, %s sensor", self.vehicle.sysid,
                      self.vehicle.url, self.adapter.flavour, sensor.name)
        return True

    def ask_for_telemetry(self, sensor: SensorSource) -> None:
        assert self.adapter is not None
        position_us = (round(POSITION_INTERVAL_S * 1e6) if sensor.wants_positions
                       else LOCKSTEP_INTERVAL_US if self.lockstep else POSITION_INTERVAL_US)
        # the agent needs positions and progress, not a 50 Hz attitude stream
        self.vehicle.set_message_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                          position_us)
        self.vehicle.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, ATTITUDE_INTERVAL_US)
        if self.lockstep:
            for msg_id in LOCKSTEP_SLOWED:
                self.vehicle.set_message_interval(msg_id, LOCKSTEP_INTERVAL_US)
        self.adapter.request_telemetry(self.vehicle)

    @property
    def restarted(self) -> bool:
        """The vehicle rebooted in flight (its boot time went back): it is on the ground
        again, without the mission."""
        finished = self.report.done or self.report.lost or bool(self.report.error)
        return (not self.lockstep and self.started and not finished
                and self.vehicle.state.boots > self._boots_seen)

    def restart_flight(self, sensor: SensorSource) -> None:
        """After a vehicle restart: ask for telemetry again and plan from the cell it
        stands in; the caller then takes off again (take_off)."""
        self._boots_seen = self.vehicle.state.boots
        self.report.vehicle_restarts += 1
        self.started = False
        sensor.vehicle_restarted()
        self.log.warning("vehicle %d restarted in flight; planning the rest of the trip from "
                         "where it is", self.vehicle.sysid)
        self.ask_for_telemetry(sensor)
        pos = self.grid_position()
        if pos is not None:
            cell = self.tracker.clamp(pos)
            self.tracker.restart_at(cell)
            self.knowledge.restart_at(cell, self.vehicle.state.position_time_s or 0.0)

    def fail_on_log(self) -> None:
        """The state log could not be written: this agent stops."""
        self.fail(f"{self.knowledge.log_error}; this agent stopped, its vehicle flies on "
                  "with its last mission")

    def take_off(self, first_mission: Callable[[], bool]) -> bool:
        """Wait until the vehicle is ready, put the first mission on it (first_mission:
        True once it holds it) and start it. False (with the report's error) if it
        cannot start."""
        assert self.adapter is not None
        try:
            self.adapter.wait_ready(self.vehicle, self.ready_timeout,
                                    lambda: self.pump(0.05), self.stopped)
        except StartError as exc:
            self.fail(str(exc))
            return False
        while not self.stopped() and not first_mission():
            if self.knowledge.log_error:
                self.fail_on_log()
                return False
            self.log.error("initial upload failed; retrying")
            end = time.monotonic() + 0.5
            while time.monotonic() < end and not self.stopped():
                self.pump(0.05)
        try:
            self.adapter.start(self.vehicle, self.ready_timeout)
        except StartError as exc:
            self.fail(str(exc))
            return False
        self.started = True
        return True

    def on_step(self, msg: Any) -> ls.Step | None:
        """A lockstep TUNNEL from the vehicle: the newest step of this vehicle (returned
        if it is one)."""
        try:
            m = ls.decode(bytes(msg.payload)[:int(msg.payload_length)])
        except ValueError:
            return None
        if (isinstance(m, ls.Step) and m.sysid == self.vehicle.sysid
                and (self.step is None or m.step >= self.step.step)):
            self.step = m
            return m
        return None

    def check_done(self, holds_mission: bool) -> None:
        """Done at the goal, or lost; holds_mission: a mission was uploaded."""
        st = self.step
        vs = self.vehicle.state
        assert self.adapter is not None
        plan = self.tracker.plan
        if self.lockstep and st is not None:
            if st.state == ls.STATE_DONE:
                self.report.done = True
            elif st.state == ls.STATE_LOST:
                self.report.lost = True
        elif plan[0] == self.spec.goal and (
                vs.mission_state == mavlink.MISSION_STATE_COMPLETE or len(plan) == 1):
            self.report.done = True
        elif self.adapter.arrived(vs) and holds_mission and self.at_goal():
            # the vehicle says it is done at the goal, but reports went missing on the way:
            # what it flew is the rest of the plan
            filled = self.knowledge.fill_to(self.spec.goal)
            self.log.warning("mission complete at the goal; %d cells without a sensor report "
                             "filled in from the plan", filled)
            self.report.done = True
        if self.report.done or not self.vehicle.lost:
            self._silent_since = None
        elif self.lockstep or not self.started:
            self.report.lost = True
            self.log.warning("vehicle %d lost: no heartbeat", self.vehicle.sysid)
        elif self._silent_since is None:
            self._silent_since = time.monotonic()
            self.log.warning("vehicle %d silent; waiting up to %g s for it to come back",
                             self.vehicle.sysid, VEHICLE_BACK_S)
        elif time.monotonic() - self._silent_since > VEHICLE_BACK_S:
            self.report.lost = True
            self.log.warning("vehicle %d lost: no heartbeat for %g s", self.vehicle.sysid,
                             VEHICLE_BACK_S + HEARTBEAT_LOST_S)

    def at_goal(self) -> bool:
        pos = self.grid_position()
        return pos is not None and self.tracker.clamp(pos) == self.spec.goal


__all__ = ["FlightLifecycle"]
