"""One planning agent: the companion computer of one UAV (docs/loop.md).

It holds its own belief, takes its vehicle's sensor reports, shares every new
observation with the other agents over the swarm link, and replans (docs/model.md)
whenever it learns something new: belief update, w sweep within the remaining budget,
mission items, upload while the vehicle flies, set current so that the vehicle flies on
from where it is. Observations that arrive during a replan are coalesced into the next.

The agent wires parts with one job each: the vehicle link (vehicle.py), the autopilot
adapter (autopilots/), the sensor source (sensors.py), what it knows (knowledge.py),
where the vehicle is along its plan (tracker.py), the flight lifecycle (lifecycle.py),
the replanning (replanner.py), when to acknowledge a lockstep step (stepgate.py)
and swarm sync (sync.py over swarm.py's link).
"""

from __future__ import annotations

import contextlib
import logging
import math
import select
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.link import LinkConfig
from mavlink_bridge.observations import PAYLOAD_TYPE_OBSERVATION, ObservationReceiver
from mavlink_bridge.planner_share import PAYLOAD_TYPE_PLANNER
from mavlink_bridge.signing import SigningConfig
from mavplan.daemon.control import ChangeEffect, PlannerControl, SettingsChange, status_line
from mavplan.daemon.ground import GroundLink
from mavplan.daemon.knowledge import Knowledge
from mavplan.daemon.lifecycle import FlightLifecycle
from mavplan.daemon.plan_slots import PlanSlots
from mavplan.daemon.replanner import Replanner
from mavplan.daemon.report import AgentReport, ChangeRecord, ReplanRecord
from mavplan.daemon.scheduled import ScheduleFollower
from mavplan.daemon.sensors import SensorSource, make_sensor
from mavplan.daemon.stepgate import StepGate
from mavplan.daemon.store import ObservationStore
from mavplan.daemon.swarm import SwarmLink, SwarmTransport
from mavplan.daemon.sync import SwarmSync
from mavplan.daemon.tracker import PlanTracker
from mavplan.daemon.vehicle import VehicleLink
from mission_planner.metrics import Flight
from mission_planner.scenario import Scenario, UavSpec
from mission_planner.schedule import planner_of, run_with
from mission_planner.simulate import RunConfig

log = logging.getLogger(__name__)

PUMP_BATCH = 200            # messages handled per link per pass of the main loop
LOCKSTEP_DIGEST_S = 0.1    # reports of a step seem lost: digests this often until recovered
FINAL_SYNC_S = 10.0        # at the end, how long to wait for the peers' digests to match


@dataclass
class AgentOptions:
    scenario: Scenario
    index: int                      # position of the UAV in scenario.fleet.uavs
    run: RunConfig
    vehicle_url: str
    swarm_bind: tuple[str, int]
    swarm_peers: dict[int, tuple[str, int]]   # agent id -> address
    lockstep: bool = False
    signing: SigningConfig | None = None
    swarm_link: LinkConfig | None = None
    state_dir: Path | None = None
    missions_dir: Path | None = None
    tlog_dir: Path | None = None
    autopilot: str = "auto"
    sensor: str = "auto"
    seed: int = 0
    ready_timeout: float = 60.0
    ground: GroundLink | None = None
    plan_slots: PlanSlots | None = None   # shared by the process's agents (real time)


class Agent:
    def __init__(self, opts: AgentOptions) -> None:
        self.opts = opts
        sc = opts.scenario
        self.spec: UavSpec = sc.fleet.uavs[opts.index]
        self.agent_id = opts.index + 1          # swarm identity and observer id
        self.uav_id = self.spec.id
        self.stop_event = threading.Event()
        self.fleet_done = threading.Event()   # set by the runner once every agent finished
        self.log = logging.getLogger(f"{__name__}.uav{self.uav_id}")
        self.report = AgentReport(self.uav_id, self.agent_id, Flight(self.uav_id))
        self.tracker = PlanTracker(self.spec.start, (sc.grid.nx, sc.grid.ny))
        self.knowledge = Knowledge(
            sc, self.agent_id, self.report.flight, self.tracker,
            None if opts.state_dir is None else opts.state_dir / f"uav{self.uav_id}.jsonl")
        self.sensor: SensorSource = make_sensor(opts.sensor, sc, self.agent_id, opts.seed,
                                                self.knowledge.first_seq)
        self.gate = StepGate()

        self.vehicle = VehicleLink(
            opts.vehicle_url, expected_sysid=self.agent_id, signing=opts.signing,
            tlog=None if opts.tlog_dir is None else opts.tlog_dir / f"uav{self.uav_id}.tlog")
        self.vehicle.on_own_message(self._on_vehicle)
        self.swarm = SwarmLink(
            SwarmTransport(opts.swarm_bind, list(opts.swarm_peers.values()), opts.swarm_link,
                           opts.index),
            opts.swarm_peers, self.agent_id, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, opts.signing)
        self.swarm.conn.add_listener(self._on_swarm)
        self.sync = SwarmSync(self.agent_id, self.store)
        # a mission transfer over a bad link can take tens of seconds: the peers keep getting
        # this agent's digests meanwhile, or they take it for gone, and their reports are
        # read as they come, not left to fill the socket (docs/loop.md, "Several processes")
        self.vehicle.client.while_waiting = self._while_vehicle_waits
        self.swarm_rx = ObservationReceiver(grid_size=(sc.grid.nx, sc.grid.ny))
        self._swarm_drained = True

        self.flight = FlightLifecycle(
            sc, self.spec, self.vehicle, self.report, self.knowledge, self.tracker,
            autopilot=opts.autopilot, lockstep=opts.lockstep, ready_timeout=opts.ready_timeout,
            pump=self._pump_for, stopped=self.stop_event.is_set)
        self.replanner = Replanner(
            sc, self.spec, opts.run, self.vehicle, self.flight, self.knowledge, self.tracker,
            self.report, lockstep=opts.lockstep, ready_timeout=opts.ready_timeout,
            pump=self._pump_for, stopped=self.stop_event.is_set, missions_dir=opts.missions_dir,
            slots=opts.plan_slots)
        self.started_at = time.monotonic()
        self.control = PlannerControl(
            self.agent_id, self.uav_id, planner_of(opts.run),
            None if opts.ground is None else opts.ground.component(self.agent_id))
        self._settings: deque[SettingsChange] = deque()
        if self.knowledge.planner_record is not None:   # settings in force before a restart
            self.control.restore(self.knowledge.planner_record)
            self.replanner.reconfigure(run_with(opts.run, self.control.config))
            self.log.info("resumed planner settings: %s", self.control.config)
        self.schedule = ScheduleFollower(sc, self.spec)   # the scenario's [[planner.change]]

    @property
    def store(self) -> ObservationStore:
        return self.knowledge.store

    @property
    def step(self) -> ls.Step | None:
        """The vehicle's newest lockstep step."""
        return self.flight.step

    @property
    def finished(self) -> bool:
        return self.report.done or self.report.lost or bool(self.report.error)

    # ------------------------------------------------------------------ messages

    def _on_vehicle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "TUNNEL" and int(msg.payload_type) == ls.PAYLOAD_TYPE_LOCKSTEP:
            st = self.flight.on_step(msg)
            if st is not None and st.state in (ls.STATE_AT_CENTRE, ls.STATE_DONE):
                for obs in self.sensor.at_centre(st.cell, st.time_s):
                    if self.knowledge.own_report(obs) is not None:
                        self.swarm.share(obs)
                # the exact simulated time of the visit (reports carry ms)
                self.knowledge.retime_visit(st.cell, st.time_s)
            return
        if kind == "MISSION_ITEM_REACHED" and self.replanner.goal_item_reached(int(msg.seq)):
            t = self.vehicle.state.position_time_s or 0.0
            obs_list = self.sensor.goal_reached(self.spec.goal, t)
        else:
            obs_list = self.sensor.on_message(msg, self.flight.flying)
        for obs in obs_list:
            if self.knowledge.own_report(obs) is not None:
                self.swarm.share(obs)   # relay to the swarm once, as the same (observer, seq)
        if obs_list and not self.opts.lockstep:
            self._follow_schedule()

    def _on_swarm(self, msg: Any) -> None:
        if msg.get_type() != "TUNNEL" or msg.get_srcSystem() == self.agent_id:
            return
        ptype = int(msg.payload_type)
        if ptype == PAYLOAD_TYPE_OBSERVATION:
            obs = self.swarm_rx.handle_message(msg)
            if obs is not None:
                self.knowledge.learn(obs, "shared")
        elif ptype == PAYLOAD_TYPE_PLANNER:
            ch = self.control.on_shared(bytes(msg.payload)[:int(msg.payload_length)])
            if ch is not None:
                self._settings.append(ch)
                self.knowledge.persist(self.control.record())
        elif ptype == ls.PAYLOAD_TYPE_DIGEST:
            try:
                d = ls.decode(bytes(msg.payload)[:int(msg.payload_length)])
            except ValueError:
                return
            if isinstance(d, ls.Digest):
                resend = self.sync.on_digest(d, time.monotonic())
                if resend is not None:
                    self.swarm.resend(resend.peer, resend.observations)

    # ------------------------------------------------------------------ main loop

    def _pump(self, timeout: float) -> None:
        if self._wait_either(timeout):
            timeout = 0.0
        self.vehicle.pump(timeout, PUMP_BATCH)
        self._drain_swarm()
        self._pump_control()
        if self.sync.digest_due(time.monotonic()):
            self._send_digest()
            self.vehicle.heartbeat()

    def _wait_either(self, timeout: float) -> bool:
        """Wait up to `timeout` for a datagram from the vehicle or the swarm, whichever
        comes first (waiting on the vehicle alone would leave a peer's report in the swarm
        socket for the whole timeout: in lockstep, every step). False if it cannot (then
        the vehicle link waits on its own)."""
        vfd = self.vehicle.fileno()
        if vfd is None:
            return False
        if timeout > 0.0 and self.vehicle.drained and self._swarm_drained:
            due = self.swarm.transport.next_due()
            if due is not None:
                timeout = min(timeout, max(0.0, due - time.monotonic()))
            with contextlib.suppress(OSError, ValueError):
                select.select([vfd, self.swarm.transport.fileno()], [], [], timeout)
        return True

    def _pump_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while not self.stop_event.is_set():
            left = end - time.monotonic()
            if left <= 0.0:
                break
            self._pump(min(0.05, left))

    def _follow_schedule(self) -> None:
        """At a new cell centre: the scheduled planner changes due there, replanned with
        what was learned (docs/model.md#planner-changes)."""
        trigger = self.schedule.at_centre(self.replanner,
                                          [v.cell for v in self.report.flight.visits])
        if trigger is None:
            return
        self.control.follow(planner_of(self.replanner.config))
        kn = self.knowledge
        if kn.dirty:
            kn.dirty_trigger = f"{kn.dirty_trigger}, {trigger}"
        else:
            kn.dirty, kn.dirty_since, kn.dirty_trigger = True, time.monotonic(), trigger

    def _drain_swarm(self) -> None:
        """Handle up to PUMP_BATCH waiting swarm datagrams (`_on_swarm`), without blocking."""
        self._swarm_drained = False
        for _ in range(PUMP_BATCH):
            if self.swarm.conn.recv(0.0) is None:
                self._swarm_drained = True
                break

    def _while_vehicle_waits(self) -> None:
        """Called every few hundred ms while a mission transfer waits for the vehicle: the
        peers' reports are learned (and logged) as they come, the digest goes out when due.
        Nothing here replans or talks to the vehicle: what is learned is acted on after the
        transfer, as `Knowledge.dirty`."""
        self._drain_swarm()
        if self.sync.digest_due(time.monotonic()):
            self._send_digest()

    def _send_digest(self) -> None:
        self.swarm.send_digest(self.sync.digest(time.monotonic(), finished=self.finished))

    def run(self) -> None:
        try:
            self._run()
        except Exception:
            self.log.exception("agent failed")
            raise
        finally:
            self.close()

    def _run(self) -> None:
        if not self.flight.connect(self.sensor):
            return
        if self.flight.adapter is not None:
            self.control.attach_vehicle(self.vehicle.sysid, self.flight.adapter.flavour)
        kn = self.knowledge
        if kn.resumed and self.vehicle.state.armed:
            # a restart in flight: read back what the vehicle flies, then plan on from here
            self.replanner.adopt_flying()
            kn.dirty = True
            kn.dirty_trigger = "restart"
            self.flight.started = True
            self.schedule.at_take_off(self.replanner)   # and the changes flown through
            self.schedule.at_centre(self.replanner, [v.cell for v in self.report.flight.visits])
            self.control.follow(planner_of(self.replanner.config))
        else:
            self.schedule.at_take_off(self.replanner)   # changes at t_s = 0
            self.control.follow(planner_of(self.replanner.config))
            if not self.flight.take_off(self.replanner.first_mission):
                self._stay_in_swarm()
                return
        while not self.stop_event.is_set():
            self._pump(0.01)
            if kn.log_error:
                self.flight.fail_on_log()
                break
            self.flight.check_done(bool(self.replanner.mission_items))
            if self.flight.restarted and not self._fly_again():
                break
            if self.finished and not self.opts.lockstep:
                break
            if self._settings:
                self._apply_settings()
            if self.opts.lockstep:
                if self._lockstep_pass():
                    break
            elif kn.dirty and self.flight.flying:
                kn.dirty = False
                if not self.replanner.replan(kn.dirty_trigger):
                    kn.dirty = True   # retried on the next pass; the old mission stays
        self._stay_in_swarm()

    def _fly_again(self) -> bool:
        """The vehicle restarted in flight: from the cell it is in now, plan, upload and
        start the rest of the trip as at take-off. Everything observed so far is kept."""
        self.flight.restart_flight(self.sensor)
        self.replanner.mission = None
        self.replanner.mission_items = []
        return self.flight.take_off(self.replanner.first_mission)
    # ------------------------------------------------------------------ planner settings

    def _pump_control(self) -> None:
        """The ground station's parameter messages, and the fleet change to resend."""
        changes, shares = self.control.poll()
        for shared in shares:
            self.swarm.send_planner(shared)
        if changes or self.control.scope_changed:
            self._settings.extend(changes)
            self.control.scope_changed = False
            self.knowledge.persist(self.control.record())
        again = self.control.resend_due(time.monotonic())
        if again is not None:
            self.swarm.send_planner(again)

    def _apply_settings(self) -> None:
        """Fly the planner settings changed since the last pass (docs/parameters.md): the
        latest wins; while flying, replan and upload at once (in lockstep at the next
        step), tell the ground station what changed and what it did, record it."""
        latest = self._settings[-1]
        self._settings.clear()
        before = planner_of(self.replanner.config)
        if latest.after == before:
            return
        change = SettingsChange(before, latest.after, latest.source, latest.fleet,
                                latest.t_wall)
        old = self.replanner.config
        self.replanner.reconfigure(run_with(self.opts.run, change.after))
        rec = ChangeRecord(change.t_wall, time.monotonic() - self.started_at, change.source,
                           change.fleet, change.description)
        self.report.changes.append(rec)
        effect: ChangeEffect | None = None
        kn = self.knowledge
        if self.flight.flying and not self.opts.lockstep:
            was = self.replanner.preview(old)
            n = len(self.report.replans)
            if self.replanner.replan(f"planner change ({change.source})"):
                kn.dirty = False   # this replan used everything learned so far
            choice = self.replanner.last_choice
            now = was if choice is None else choice.chosen
            effect = ChangeEffect(was.length, now.length, was.danger_sum, now.danger_sum)
            rec.path_before, rec.path_after = was.length, now.length
            rec.danger_before, rec.danger_after = was.danger_sum, now.danger_sum
            if len(self.report.replans) > n:
                r = self.report.replans[-1]
                rec.plan_ms, rec.upload_ms, rec.uploaded = r.plan_ms, r.upload_ms, r.uploaded
                rec.mission = self.replanner.mission_count
                if r.uploaded:
                    rec.set_to_upload_s = time.time() - change.t_wall
        elif self.flight.flying:   # lockstep: the replan comes with the next step
            kn.dirty, kn.dirty_trigger = True, f"planner change ({change.source})"
        line = status_line(self.uav_id, change, effect)
        self.log.info("%s (%s)", line, change.source)
        self.control.announce(line)

    def _lockstep_pass(self) -> bool:
        """One pass in lockstep: replan and acknowledge the step once every report it
        counts is held. True once the last step (done or lost) is acknowledged."""
        st = self.step
        if st is None or not self.gate.pending(st):
            return self.finished
        now = time.monotonic()
        comms = self.swarm.comms   # over a [comms] link: every report due by then
        complete = None if comms is None else comms.step_ready(self.agent_id, st, self.store)
        decision = self.gate.decide(st, self.store.total, self.finished, now, complete)
        if not decision.act:
            # wait for the swarm; once a report seems lost, ask for what is missing
            # more often than the periodic digest does
            if decision.ask and self.sync.digest_due(now, LOCKSTEP_DIGEST_S):
                self._send_digest()
            return False
        if st.state == ls.STATE_AT_CENTRE and not self.finished:
            self._follow_schedule()
        kn = self.knowledge
        at_goal = st.cell == self.spec.goal and st.state != ls.STATE_FLYING
        if kn.dirty and not self.finished and not at_goal:   # arrived: nothing to plan
            kn.dirty = False
            if not self.replanner.replan(kn.dirty_trigger):
                kn.dirty = True
                return False
        kn.dirty = False
        wake = math.inf if comms is None else comms.next_instant(st.time_s)
        n, data = ls.tunnel_fields(ls.encode_ack(ls.Ack(st.step, wake)))
        self.vehicle.conn.mav.tunnel_send(self.vehicle.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                          ls.PAYLOAD_TYPE_LOCKSTEP, n, data)
        self.gate.acknowledged(st)
        return False

    def _stay_in_swarm(self) -> None:
        """The vehicle is done (or lost), but this agent stays in the swarm: it keeps
        receiving and answering digests until the whole fleet is done, then makes sure
        its peers hold what it holds before leaving."""
        while not self.stop_event.is_set() and not self.fleet_done.is_set():
            self._pump(0.05)
        start = time.monotonic()
        end = start + FINAL_SYNC_S
        while time.monotonic() < end and not self.stop_event.is_set():
            self._pump(0.02)
            now = time.monotonic()
            if self.sync.digest_due(now, LOCKSTEP_DIGEST_S):
                self._send_digest()
            if self.sync.converged(since=start, now=now):
                # a last digest: a peer that started its final sync after the one this
                # agent sent last sees at once that it holds the same (else it would wait
                # until this agent has been silent for PEER_SILENT_S)
                self._send_digest()
                return
        if not self.stop_event.is_set():
            self.log.warning("leaving the swarm after %g s without matching digests from "
                             "every peer: their beliefs may differ from this one",
                             FINAL_SYNC_S)

    def peers_finished(self) -> bool:
        """Every peer heard from lately says its vehicle is done (peers in other
        processes included)."""
        return self.sync.peers_finished(time.monotonic())

    def close(self) -> None:
        self.report.belief_state = self.knowledge.belief_state()
        self.report.sensor = getattr(self.sensor, "name_now", self.sensor.name)
        for closer in (self.vehicle.close, self.swarm.close):
            try:
                closer()
            except Exception:  # pragma: no cover - closing never matters more than the run
                log.debug("close failed", exc_info=True)
        self.knowledge.close()


__all__ = ["Agent", "AgentOptions", "AgentReport", "ChangeRecord", "ReplanRecord"]
