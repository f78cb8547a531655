"""One planning agent: the companion computer of one UAV (docs/loop.md).

It holds its own belief, takes its vehicle's sensor reports, shares every new
observation with the other agents over the swarm link, and replans (docs/model.md)
whenever it learns something new: belief update, w sweep within the remaining budget,
mission items, upload while the vehicle flies, set current so that the vehicle flies on
from where it is. Observations that arrive during a replan are coalesced into the next.

The agent wires parts with one job each: the vehicle link (vehicle.py), the autopilot
adapter (autopilots/), the sensor source (sensors.py), where the vehicle is along its
plan (tracker.py), and swarm sync (sync.py over swarm.py's link).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.link import LinkConfig
from mavlink_bridge.mission_client import MissionError, compare_plans
from mavlink_bridge.observations import PAYLOAD_TYPE_OBSERVATION, Observation, ObservationReceiver
from mavlink_bridge.planner_share import PAYLOAD_TYPE_PLANNER
from mavlink_bridge.signing import SigningConfig
from mavplan.daemon.autopilots import AutopilotAdapter, StartError, adapter_for
from mavplan.daemon.control import ChangeEffect, PlannerControl, SettingsChange, status_line
from mavplan.daemon.ground import GroundLink
from mavplan.daemon.planner_params import planner_config, with_planner
from mavplan.daemon.sensors import POSITION_INTERVAL_S, SensorSource, make_sensor
from mavplan.daemon.store import ObservationStore, StateLog, obs_from_record, obs_record
from mavplan.daemon.swarm import SwarmLink, SwarmTransport
from mavplan.daemon.sync import SwarmSync
from mavplan.daemon.tracker import PlanTracker, waypoint_ahead
from mavplan.daemon.vehicle import VehicleLink
from mission_planner.geodesy import georef_for
from mission_planner.habitat import Belief
from mission_planner.metrics import Flight, Visit, block_centre
from mission_planner.mission_builder import MissionBuild, build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import Cell, Scenario, UavSpec
from mission_planner.simulate import MissionPlanner, RunConfig
from mission_planner.sweep import l_min

log = logging.getLogger(__name__)

PUMP_BATCH = 200            # messages handled per link per pass of the main loop
LOCKSTEP_LOSS_S = 0.1      # a lockstep step still short of reports after this: some were lost
LOCKSTEP_DIGEST_S = 0.1    # then digests this often until they are recovered
FINISHED_WAIT_S = 2.0      # a finished agent does not wait longer than this for the last step
FINAL_SYNC_S = 5.0         # at the end, how long to wait for the peers' digests to match
UPLOAD_ATTEMPTS = 3
STORAGE_RETRY_S = 1.0      # mission storage not ready (NO_SPACE after boot): retry after this
ATTITUDE_INTERVAL_US = 1_000_000
POSITION_INTERVAL_US = 200_000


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
    belief_state: list[list[int]] = field(default_factory=list)


class Agent:
    def __init__(self, opts: AgentOptions) -> None:
        self.opts = opts
        sc = opts.scenario
        self.spec: UavSpec = sc.fleet.uavs[opts.index]
        self.agent_id = opts.index + 1          # swarm identity and observer id
        self.uav_id = self.spec.id
        self.belief = Belief.from_scenario(sc)
        self.store = ObservationStore()
        self.planner = MissionPlanner(sc, opts.run)
        self.georef = georef_for(sc.grid)
        self.trip_l_min = l_min(self.spec.start, self.spec.goal)
        self.tracker = PlanTracker(self.spec.start, (sc.grid.nx, sc.grid.ny))
        self.report = AgentReport(self.uav_id, self.agent_id, Flight(self.uav_id))
        self.stop_event = threading.Event()
        self.fleet_done = threading.Event()   # set by the runner once every agent finished
        self.log = logging.getLogger(f"{__name__}.uav{self.uav_id}")
        self.started_at = time.monotonic()
        self.control = PlannerControl(
            self.agent_id, self.uav_id, planner_config(opts.run),
            None if opts.ground is None else opts.ground.component(self.agent_id))
        self._settings: deque[SettingsChange] = deque()
        self.last_choice: Any = None

        self.dirty = False
        self.dirty_since = 0.0
        self.dirty_trigger = ""
        self.mission: MissionBuild | None = None
        self.mission_items: list[MissionItem] = []
        self.mission_count = 0
        self.step: ls.Step | None = None
        self.step_acked = -1
        self._step_wait_since: float | None = None
        self._latencies: deque[float] = deque([0.1], maxlen=5)  # s, replan + upload
        self.adapter: AutopilotAdapter | None = None
        self.started = False

        self.statelog: StateLog | None = None
        self.resumed = False
        if opts.state_dir is not None:
            path = opts.state_dir / f"uav{self.uav_id}.jsonl"
            self._restore(StateLog.replay(path))
            self.statelog = StateLog(path)
        first_seq = max((o.seq + 1 for o in self.store if o.observer == self.agent_id),
                        default=0)
        self.sensor: SensorSource = make_sensor(opts.sensor, sc, self.agent_id, opts.seed,
                                                first_seq)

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
        self.swarm_rx = ObservationReceiver(grid_size=(sc.grid.nx, sc.grid.ny))

    # ------------------------------------------------------------------ restore

    def _restore(self, records: list[dict[str, Any]]) -> None:
        plan: list[Cell] | None = None
        flown: float | None = None
        for rec in records:
            kind = rec.get("r")
            if kind == "obs":
                obs = obs_from_record(rec)
                if self.store.add(obs):
                    self.belief.observe(obs.cells)
            elif kind == "visit":
                cell = (int(rec["c"][0]), int(rec["c"][1]))
                sensed = tuple(((int(x), int(y)), bool(o)) for x, y, o in rec.get("s", []))
                self.report.flight.visits.append(Visit(float(rec["t"]), cell, sensed))
            elif kind == "plan":
                plan = [(int(x), int(y)) for x, y in rec["p"]]
                flown = float(rec["f"])
            elif kind == "planner":
                self.control.restore(rec)
        if self.control.config != planner_config(self.planner.config):
            self.planner = MissionPlanner(self.opts.scenario,
                                          with_planner(self.opts.run, self.control.config))
            self.log.info("resumed planner settings: %s", self.control.config)
        if records:
            self.resumed = True
            visits = self.report.flight.visits
            self.tracker.resume([v.cell for v in visits], plan, flown)
            self.log.info("resumed from the state log: %d observations, %d visits",
                          self.store.total, len(visits))

    def _persist(self, record: dict[str, Any]) -> None:
        if self.statelog is not None:
            self.statelog.append(record)

    # ------------------------------------------------------------------ messages

    @property
    def flying(self) -> bool:
        """Flying its mission now: from the accepted start (a HEARTBEAT showing the mode
        may come a second later) until it disarms or arrives."""
        st = self.vehicle.state
        return (self.started and not (st.was_armed and not st.armed)
                and not self.report.done and not self.report.lost)

    def _on_vehicle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "TUNNEL" and int(msg.payload_type) == ls.PAYLOAD_TYPE_LOCKSTEP:
            self._on_step(msg)
            return
        if (kind == "MISSION_ITEM_REACHED" and self.mission is not None
                and self.mission.waypoint_cells
                and int(msg.seq) == self.mission.first_waypoint_seq
                + len(self.mission.waypoint_cells) - 1
                and self.mission.waypoint_cells[-1] == self.spec.goal):
            t = self.vehicle.state.position_time_s or 0.0
            for obs in self.sensor.goal_reached(self.spec.goal, t):
                self._own_report(obs)
            return
        for obs in self.sensor.on_message(msg, self.flying):
            self._own_report(obs)

    def _on_step(self, msg: Any) -> None:
        try:
            m = ls.decode(bytes(msg.payload)[:int(msg.payload_length)])
        except ValueError:
            return
        if (isinstance(m, ls.Step) and m.sysid == self.vehicle.sysid
                and (self.step is None or m.step >= self.step.step)):
            self.step = m
            visits = self.report.flight.visits
            if (m.state in (ls.STATE_AT_CENTRE, ls.STATE_DONE) and visits
                    and visits[-1].cell == m.cell):
                # the exact simulated time of the visit (reports carry ms)
                v = visits[-1]
                visits[-1] = Visit(m.time_s, v.cell, v.sensed)

    def _on_swarm(self, msg: Any) -> None:
        if msg.get_type() != "TUNNEL" or msg.get_srcSystem() == self.agent_id:
            return
        ptype = int(msg.payload_type)
        if ptype == PAYLOAD_TYPE_OBSERVATION:
            obs = self.swarm_rx.handle_message(msg)
            if obs is not None:
                self._learn(obs, "shared")
        elif ptype == PAYLOAD_TYPE_PLANNER:
            ch = self.control.on_shared(bytes(msg.payload)[:int(msg.payload_length)])
            if ch is not None:
                self._settings.append(ch)
                self._persist(self.control.record())
        elif ptype == ls.PAYLOAD_TYPE_DIGEST:
            try:
                d = ls.decode(bytes(msg.payload)[:int(msg.payload_length)])
            except ValueError:
                return
            if isinstance(d, ls.Digest):
                resend = self.sync.on_digest(d, time.monotonic())
                if resend is not None:
                    self.swarm.resend(resend.peer, resend.observations)

    def _own_report(self, obs: Observation) -> None:
        centre = block_centre([c for c, _ in obs.cells], self.opts.scenario.grid)
        new = self._learn(obs, "own")
        if centre is not None and new is not None:
            visits = self.report.flight.visits
            if not visits or visits[-1].cell != centre:
                t = obs.time_ms / 1000.0
                if visits:
                    # reports missed (e.g. while the daemon was down): the cells in between
                    # come from the plan the vehicle flew
                    for cell in self.tracker.between(visits[-1].cell, centre):
                        self._add_visit(Visit(t, cell, ()))
                self._add_visit(Visit(t, centre, obs.cells))
                self.tracker.advance_to(centre)
        if new is not None:  # relay to the swarm once, as the same (observer, seq)
            self.swarm.share(obs)

    def _add_visit(self, visit: Visit) -> None:
        self.report.flight.visits.append(visit)
        self._persist({"r": "visit", "t": visit.time_s, "c": list(visit.cell),
                       "s": [[x, y, int(o)] for (x, y), o in visit.sensed]})

    def _learn(self, obs: Observation, source: str) -> Observation | None:
        """Store, log (durably) and apply; returns obs if it was not held before."""
        if not self.store.add(obs):
            return None
        self._persist(obs_record(obs))
        if self.belief.observe(obs.cells) and not self.dirty:
            self.dirty = True
            self.dirty_since = time.monotonic()
            self.dirty_trigger = f"{source} obs {obs.observer}:{obs.seq}"
        return obs

    # ------------------------------------------------------------------ planning

    def _grid_position(self) -> tuple[float, float] | None:
        pos = self.vehicle.state.position_e7
        if pos is None:
            return None
        u, v = self.georef.latlon_to_grid(pos[0] / 1e7, pos[1] / 1e7)
        return float(u), float(v)

    def _position_now(self) -> tuple[float, float] | None:
        """The grid position for picking the waypoint ahead (none in lockstep: the vehicle
        is held at the step's cell)."""
        return None if self.opts.lockstep else self._grid_position()

    def _origin(self) -> tuple[Cell, float, list[Cell]]:
        """(plan origin, flown at origin, cells kept before it)."""
        st = self.step
        if self.opts.lockstep and st is not None:
            flying = st.state == ls.STATE_FLYING and st.next_cell[0] >= 0
            o = self.tracker.origin_at_step(st.cell, st.next_cell if flying else None)
        else:
            cells_per_s = self.spec.speed_mps / self.opts.scenario.grid.cell_size_m
            # the slowest recent replan: a vehicle that passes the origin before its new
            # mission is up has to cut across to it
            lead = max(self._latencies) * self.vehicle.time_rate.rate * cells_per_s
            o = self.tracker.origin_at(self._grid_position(), self.flying, lead)
        return o.cell, o.flown, o.head

    def replan(self, trigger: str, first: bool = False) -> bool:
        """Plan from the current belief; upload if the path changed. True if the vehicle
        holds a valid mission for the current belief afterwards."""
        t0 = time.monotonic()
        since = self.dirty_since if self.dirty_since else t0   # the triggering observation
        origin, flown_at, head = self._origin()
        req = self.planner.request(origin, self.spec.goal, self.trip_l_min, flown_at)
        choice = self.planner.plan(self.belief.danger(), [req])[0]
        self.last_choice = choice
        path = choice.chosen.path
        t1 = time.monotonic()
        changed = self.tracker.replace(head, path) or first
        if not first and origin == self.spec.goal:
            changed = False   # arriving: the ending (land, loiter, RTL) is already flying
        self._persist({"r": "plan", "p": [list(c) for c in self.tracker.plan],
                       "f": self.tracker.flown})
        uploaded = False
        ok = True
        if changed:
            ok = self._upload(path, include_takeoff=first)
            uploaded = ok
        t2 = time.monotonic()
        rec = ReplanRecord(trigger, t0, (t1 - t0) * 1e3, (t2 - t1) * 1e3,
                           (t2 - since) * 1e3, choice.chosen.w, choice.budget, uploaded)
        if uploaded and not first:
            self._latencies.append(t2 - t0)
        if not first:
            self.report.replans.append(rec)
            self.report.flight.replans += 1
        self.log.info("replan (%s): %.1f ms plan, %.1f ms upload, %.1f ms since the "
                      "observation, w=%.2f, budget left %s, %s",
                      trigger, rec.plan_ms, rec.upload_ms, rec.latency_ms, rec.w,
                      "-" if choice.budget is None else f"{choice.budget:.2f}",
                      "uploaded" if uploaded else ("unchanged" if ok else "UPLOAD FAILED"))
        return ok

    def _upload(self, path: list[Cell], include_takeoff: bool) -> bool:
        assert self.adapter is not None
        build = build_mission(self.opts.scenario, self.uav_id, path,
                              autopilot=self.adapter.flavour, include_takeoff=include_takeoff)
        items = build.items
        if not include_takeoff and self.adapter.marks_current:
            # the vehicle switches to the new mission as soon as it is complete: name the
            # item to fly to in the upload itself (then confirmed by set current)
            k = waypoint_ahead(path, build.waypoint_cells, self._position_now())
            seq = build.first_waypoint_seq + k
            items = [replace(it, current=int(it.seq == seq)) for it in items]
        attempt = 0
        end = time.monotonic() + self.opts.ready_timeout
        while attempt < UPLOAD_ATTEMPTS and not self.stop_event.is_set():
            try:
                self.vehicle.client.upload(items)
                self.mission = build
                if not include_takeoff:
                    k = waypoint_ahead(path, build.waypoint_cells, self._position_now())
                    self.adapter.set_current(self.vehicle, build.first_waypoint_seq + k)
                self.mission_items = build.items
                self.mission_count += 1
                self.report.uploads += 1
                self._save_mission(build.items)
                return True
            except MissionError as exc:
                if self.adapter.retry_upload_later(exc) and time.monotonic() < end:
                    self.log.info("mission storage not ready (%s); retrying", exc)
                    self._pump_for(STORAGE_RETRY_S)
                    continue
                attempt += 1
                self.report.upload_failures += 1
                self.log.warning("upload attempt %d failed: %s", attempt, exc)
        return False

    def _save_mission(self, items: list[MissionItem]) -> None:
        if self.opts.missions_dir is None:
            return
        from mission_planner.mission_builder import home_of
        from mission_planner.plan_file import make_plan, write_plan

        self.opts.missions_dir.mkdir(parents=True, exist_ok=True)
        path = self.opts.missions_dir / f"uav{self.uav_id}_{self.mission_count:03d}.plan"
        write_plan(path, make_plan(items, home_of(self.opts.scenario, self.uav_id)))

    # ------------------------------------------------------------------ main loop

    def _pump(self, timeout: float) -> None:
        self.vehicle.pump(timeout, PUMP_BATCH)
        for _ in range(PUMP_BATCH):
            if self.swarm.conn.recv(0.0) is None:
                break
        changes, shares = self.control.poll()
        for shared in shares:
            self.swarm.send_planner(shared)
        if changes:
            self._settings.extend(changes)
            self._persist(self.control.record())
        again = self.control.resend_due(time.monotonic())
        if again is not None:
            self.swarm.send_planner(again)
        if self.sync.digest_due(time.monotonic()):
            self._send_digest()
            self.vehicle.heartbeat()

    def _pump_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not self.stop_event.is_set():
            self._pump(0.05)

    def _send_digest(self) -> None:
        self.swarm.send_digest(self.sync.digest(time.monotonic(), finished=self.finished))

    @property
    def finished(self) -> bool:
        return self.report.done or self.report.lost or bool(self.report.error)

    def _check_done(self) -> None:
        st = self.step
        vs = self.vehicle.state
        assert self.adapter is not None
        plan = self.tracker.plan
        if self.opts.lockstep and st is not None:
            if st.state == ls.STATE_DONE:
                self.report.done = True
            elif st.state == ls.STATE_LOST:
                self.report.lost = True
        elif plan[0] == self.spec.goal and (
                vs.mission_state == mavlink.MISSION_STATE_COMPLETE or len(plan) == 1):
            self.report.done = True
        elif self.adapter.arrived(vs) and self.mission_items and self._at_goal():
            # the vehicle says it is done at the goal, but reports went missing on the way:
            # what it flew is the rest of the plan
            visits = self.report.flight.visits
            filled = 0
            if visits:
                for cell in self.tracker.between(visits[-1].cell, self.spec.goal) + [
                        self.spec.goal]:
                    if cell != visits[-1].cell:
                        self._add_visit(Visit(visits[-1].time_s, cell, ()))
                        filled += 1
            self.log.warning("mission complete at the goal; %d cells without a sensor report "
                             "filled in from the plan", filled)
            self.report.done = True
        if self.vehicle.lost and not self.report.done:
            self.report.lost = True
            self.log.warning("vehicle %d lost: no heartbeat", self.vehicle.sysid)

    def _at_goal(self) -> bool:
        pos = self._grid_position()
        return pos is not None and self.tracker.clamp(pos) == self.spec.goal

    def run(self) -> None:
        try:
            self._run()
        except Exception:
            self.log.exception("agent failed")
            raise
        finally:
            self.close()

    def _fail(self, reason: str) -> None:
        self.report.error = (f"uav {self.uav_id} (vehicle {self.vehicle.url}, system "
                             f"{self.vehicle.sysid}): {reason}")
        self.log.error("%s", self.report.error)

    def _connect(self) -> bool:
        """Wait for the vehicle's HEARTBEAT, pick its adapter, ask for telemetry."""
        end = time.monotonic() + self.opts.ready_timeout
        while not self.vehicle.state.heard:
            if self.stop_event.is_set():
                return False
            if time.monotonic() > end:
                self._fail(f"no HEARTBEAT in {self.opts.ready_timeout:g} s")
                return False
            self._pump(0.05)
        self.adapter = adapter_for(self.opts.autopilot, self.vehicle.state)
        self.control.attach_vehicle(self.vehicle.sysid, self.adapter.flavour)
        self.report.autopilot = self.adapter.flavour
        self.report.sysid = self.vehicle.sysid
        position_us = (round(POSITION_INTERVAL_S * 1e6) if self.sensor.wants_positions
                       else POSITION_INTERVAL_US)
        # the agent needs positions and progress, not a 50 Hz attitude stream
        self.vehicle.set_message_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                          position_us)
        self.vehicle.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, ATTITUDE_INTERVAL_US)
        self.adapter.request_telemetry(self.vehicle)
        self.log.info("vehicle system %d on %s: %s autopilot, %s sensor", self.vehicle.sysid,
                      self.vehicle.url, self.adapter.flavour, self.sensor.name)
        return True

    def _take_off(self) -> bool:
        assert self.adapter is not None
        try:
            self.adapter.wait_ready(self.vehicle, self.opts.ready_timeout,
                                    lambda: self._pump(0.05), self.stop_event.is_set)
        except StartError as exc:
            self._fail(str(exc))
            return False
        while not self.stop_event.is_set() and not (self.replan("initial", first=True)
                                                     and self._read_back()):
            self.log.error("initial upload failed; retrying")
            self._pump_for(0.5)
        try:
            self.adapter.start(self.vehicle, self.opts.ready_timeout)
        except StartError as exc:
            self._fail(str(exc))
            return False
        self.started = True
        return True

    def _read_back(self) -> bool:
        """Before flying, where the autopilot asks for it (a failed ArduPilot upload can
        leave a partly overwritten mission): the vehicle holds the mission's stored form."""
        assert self.adapter is not None
        if not self.adapter.verify_before_flight:
            return True
        try:
            got = self.vehicle.client.download()
        except MissionError as exc:
            self.log.warning("read-back of the first mission failed: %s", exc)
            return False
        diffs = compare_plans(self.mission_items, got, skip_home=True,
                              autopilot=self.adapter.flavour)
        if diffs:
            self.log.warning("the vehicle holds another mission than the one uploaded: %s",
                             "; ".join(diffs[:3]))
        return not diffs

    def _run(self) -> None:
        if not self._connect():
            return
        if self.resumed and self.vehicle.state.armed:
            # a restart in flight: read back what the vehicle flies, then plan on from here
            try:
                self.mission_items = self.vehicle.client.download()
                self.log.info("resumed: vehicle flies a mission of %d items",
                              len(self.mission_items))
            except MissionError as exc:
                self.log.warning("could not read back the mission: %s", exc)
            self.dirty = True
            self.dirty_trigger = "restart"
            self.started = True
        elif not self._take_off():
            self._stay_in_swarm()
            return
        while not self.stop_event.is_set():
            self._pump(0.01)
            self._check_done()
            if self.finished and not self.opts.lockstep:
                break
            if self._settings:
                self._apply_settings()
            if self.opts.lockstep:
                if self._lockstep_pass():
                    break
            elif self.dirty and self.flying:
                self.dirty = False
                if not self.replan(self.dirty_trigger):
                    self.dirty = True   # retried on the next pass; the old mission stays
        self._stay_in_swarm()

    # ------------------------------------------------------------------ planner settings

    def _apply_settings(self) -> None:
        """Fly the planner settings changed since the last pass (docs/parameters.md): the
        latest wins; while flying, replan and upload at once (in lockstep at the next
        step), tell the ground station what changed and record it."""
        changes = list(self._settings)
        self._settings.clear()
        change = changes[-1]
        before = planner_config(self.planner.config)
        after = change.after
        if after == before:
            return
        change = SettingsChange(before, after, change.source, change.fleet, change.t_wall)
        old = self.planner
        self.planner = MissionPlanner(self.opts.scenario, with_planner(self.opts.run, after))
        rec = ChangeRecord(change.t_wall, time.monotonic() - self.started_at, change.source,
                           change.fleet, change.description)
        self.report.changes.append(rec)
        effect: ChangeEffect | None = None
        if self.flying and not self.opts.lockstep and self.adapter is not None:
            origin, flown_at, _ = self._origin()
            danger = self.belief.danger()
            was = old.plan(danger, [old.request(origin, self.spec.goal, self.trip_l_min,
                                                flown_at)])[0].chosen
            n = len(self.report.replans)
            ok = self.replan(f"planner change ({change.source})")
            self.dirty = self.dirty and not ok
            now = self.last_choice.chosen if self.last_choice is not None else was
            effect = ChangeEffect(was.length, now.length, was.danger_sum, now.danger_sum)
            rec.path_before, rec.path_after = was.length, now.length
            rec.danger_before, rec.danger_after = was.danger_sum, now.danger_sum
            if len(self.report.replans) > n:
                r = self.report.replans[-1]
                rec.plan_ms, rec.upload_ms, rec.uploaded = r.plan_ms, r.upload_ms, r.uploaded
                rec.mission = self.mission_count
                if r.uploaded:
                    rec.set_to_upload_s = time.time() - change.t_wall
        elif self.flying and self.opts.lockstep:
            self.dirty, self.dirty_trigger = True, f"planner change ({change.source})"
        line = status_line(self.uav_id, change, effect)
        self.log.info("%s (%s)", line, change.source)
        self.control.announce(line)

    def _lockstep_pass(self) -> bool:
        """One pass in lockstep: replan and acknowledge the step once every report it
        counts is held. True once the last step (done or lost) is acknowledged."""
        st = self.step
        if st is None or st.step <= self.step_acked:
            return self.finished
        if self.store.total < st.total_reports:
            now = time.monotonic()
            if self._step_wait_since is None:
                self._step_wait_since = now
            waited = now - self._step_wait_since
            if not (self.finished and waited > FINISHED_WAIT_S):
                # wait for the swarm; once a report seems lost, ask for what is missing
                # more often than the periodic digest does
                if waited > LOCKSTEP_LOSS_S and self.sync.digest_due(now, LOCKSTEP_DIGEST_S):
                    self._send_digest()
                return False
        self._step_wait_since = None
        if self.dirty and not self.finished:
            self.dirty = False
            if not self.replan(self.dirty_trigger):
                self.dirty = True
                return False
        self.dirty = False
        n, data = ls.tunnel_fields(ls.encode_ack(ls.Ack(st.step)))
        self.vehicle.conn.mav.tunnel_send(self.vehicle.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                          ls.PAYLOAD_TYPE_LOCKSTEP, n, data)
        self.step_acked = st.step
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
                break

    def peers_finished(self) -> bool:
        """Every peer heard from lately says its vehicle is done (peers in other
        processes included)."""
        return self.sync.peers_finished(time.monotonic())

    def close(self) -> None:
        self.report.belief_state = [[int(x), int(y), s] for (x, y), s in
                                    ((c, int(o)) for c, o in self.belief.observed_cells())]
        self.report.sensor = getattr(self.sensor, "name_now", self.sensor.name)
        for closer in (self.vehicle.close, self.swarm.close):
            try:
                closer()
            except Exception:  # pragma: no cover - closing never matters more than the run
                log.debug("close failed", exc_info=True)
        if self.statelog is not None:
            self.statelog.close()


__all__ = ["Agent", "AgentOptions", "AgentReport", "ReplanRecord"]
