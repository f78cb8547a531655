"""One planning agent: the companion computer of one UAV (issue 5).

It holds its own belief, takes its vehicle's sensor reports, shares every new
observation with the other agents over the swarm link, and replans (MODEL.md section 7)
whenever it learns something new: belief update, w sweep within the remaining budget,
mission items, upload while the vehicle flies, set current so that the vehicle flies on
from where it is. Observations that arrive during a replan are coalesced into the next.

Where the vehicle is: in lockstep the SITL says it at every step (the last cell centre
reached and the next one); otherwise the agent follows its own vehicle's sensor reports
(one per cell centre reached) along the plan it uploaded. A replan always starts at the
cell the vehicle is flying to (or at, when exactly there), as the simulation does.
"""

from __future__ import annotations

import contextlib
import logging
import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.connection import MavConnection, open_connection
from mavlink_bridge.link import LinkConfig
from mavlink_bridge.mission_client import MissionClient, MissionError
from mavlink_bridge.observations import (
    KIND_SHARED,
    PAYLOAD_TYPE_OBSERVATION,
    Observation,
    ObservationReceiver,
    ObservationSender,
)
from mavlink_bridge.signing import SigningConfig
from mavplan.daemon.store import ObservationStore, StateLog, obs_from_record, obs_record
from mavplan.daemon.swarm import SwarmTransport
from mission_planner.geodesy import georef_for
from mission_planner.habitat import Belief
from mission_planner.metrics import Flight, Visit, block_centre
from mission_planner.mission_builder import build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import Cell, Scenario, UavSpec
from mission_planner.simulate import MissionPlanner, RunConfig, step_length
from mission_planner.sweep import l_min

log = logging.getLogger(__name__)

COMPANION_COMPONENT = 191          # MAV_COMP_ID_ONBOARD_COMPUTER
HEARTBEAT_LOST_S = 3.0
PUMP_BATCH = 200            # messages handled per link per pass of the main loop
PEER_SILENT_S = 3.0         # a peer without digests for this long is taken as gone
RESEND_LIMIT = 32           # observations resent in answer to one digest
DIGEST_PERIOD_S = 0.5
LOCKSTEP_LOSS_S = 0.1      # a lockstep step still short of reports after this: some were lost
LOCKSTEP_DIGEST_S = 0.1    # then digests this often until they are recovered
FINISHED_WAIT_S = 2.0      # a finished agent does not wait longer than this for the last step
FINAL_SYNC_S = 5.0         # at the end, how long to wait for the peers' digests to match
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_SET_MESSAGE_INTERVAL = 511
TELEMETRY_INTERVALS = ((33, 200_000), (30, 1_000_000))  # GLOBAL_POSITION_INT 5 Hz, ATTITUDE 1 Hz
PX4_MAIN_AUTO = 4
PX4_SUB_MISSION = 4
MAV_MODE_FLAG_SAFETY_ARMED = 128
MISSION_STATE_COMPLETE = 5


@dataclass
class AgentOptions:
    scenario: Scenario
    index: int                      # position of the UAV in scenario.fleet.uavs
    run: RunConfig
    vehicle_url: str
    swarm_bind: tuple[str, int]
    swarm_peers: list[tuple[str, int]]
    lockstep: bool = False
    signing: SigningConfig | None = None
    swarm_link: LinkConfig | None = None
    state_dir: Path | None = None
    missions_dir: Path | None = None
    tlog_dir: Path | None = None
    autopilot: str = "px4"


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
    replans: list[ReplanRecord] = field(default_factory=list)
    uploads: int = 0
    upload_failures: int = 0
    belief_state: list[list[int]] = field(default_factory=list)


def nearest_edge(path: list[Cell], pos: tuple[float, float]) -> tuple[int | None, float]:
    """Index j of the edge path[j] -> path[j+1] (between cell centres) nearest to `pos`
    (grid coordinates), and the distance in cells; (None, inf) for a single cell."""
    best: tuple[int | None, float] = (None, math.inf)
    px, py = pos
    for j in range(len(path) - 1):
        ax, ay = path[j][0] + 0.5, path[j][1] + 0.5
        dx, dy = path[j + 1][0] + 0.5 - ax, path[j + 1][1] + 0.5 - ay
        t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
        d = math.hypot(px - ax - t * dx, py - ay - t * dy)
        if d < best[1] - 1e-12:
            best = (j, d)
    return best


class _TlogWriter:
    """MAVLink telemetry log as pymavlink writes it: 8-byte big-endian usec, then the frame."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "ab")  # noqa: SIM115 - held open

    def write(self, frame: bytes) -> None:
        usec = int(time.time() * 1e6)
        self._fh.write(usec.to_bytes(8, "big") + frame)

    def close(self) -> None:
        self._fh.close()


class Agent:
    def __init__(self, opts: AgentOptions) -> None:
        self.opts = opts
        sc = opts.scenario
        self.spec: UavSpec = sc.fleet.uavs[opts.index]
        self.sysid = opts.index + 1
        self.uav_id = self.spec.id
        self.sysid_to_uav = {i + 1: u.id for i, u in enumerate(sc.fleet.uavs)}
        self.belief = Belief.from_scenario(sc)
        self.store = ObservationStore()
        self.planner = MissionPlanner(sc, opts.run)
        self.georef = georef_for(sc.grid)
        self.trip_l_min = l_min(self.spec.start, self.spec.goal)
        self.report = AgentReport(self.uav_id, self.sysid, Flight(self.uav_id))
        self.stop_event = threading.Event()
        self.fleet_done = threading.Event()   # set by the runner once every agent finished
        self.log = logging.getLogger(f"{__name__}.uav{self.uav_id}")

        self.plan: list[Cell] = [self.spec.start]   # plan[0]: last cell centre reached
        self.flown = 0.0
        self.dirty = False
        self.dirty_since = 0.0
        self.mission_items: list[MissionItem] = []
        self.mission_count = 0
        self.last_heartbeat = 0.0
        self.vehicle_armed = False
        self.was_armed = False
        self.vehicle_mode = 0
        self.mission_state = 0
        self.step: ls.Step | None = None
        self.step_acked = -1
        self.position_e7: tuple[int, int] | None = None
        self._passed: set[Cell] = set()
        self._last_digest = 0.0
        self._step_wait_since: float | None = None
        self._peer_seen: dict[int, float] = {}
        self._clock: deque[tuple[float, float]] = deque(maxlen=50)  # (wall, vehicle time)
        self._latency_estimate = 0.1   # s, smoothed replan + upload time
        self._peer_digest: dict[int, dict[int, tuple[int, int]]] = {}
        self._swarm_base = opts.swarm_bind[1] - opts.index
        self._drained = True

        self.statelog: StateLog | None = None
        self.resumed = False
        if opts.state_dir is not None:
            path = opts.state_dir / f"uav{self.uav_id}.jsonl"
            self._restore(StateLog.replay(path))
            self.statelog = StateLog(path)

        self.vehicle: MavConnection = open_connection(
            opts.vehicle_url, system_id=self.sysid, component_id=COMPANION_COMPONENT,
            signing=opts.signing)
        self.tlog: _TlogWriter | None = None
        if opts.tlog_dir is not None:
            self.tlog = _TlogWriter(opts.tlog_dir / f"uav{self.uav_id}.tlog")
        with contextlib.suppress(AttributeError, OSError):  # room for telemetry bursts
            self.vehicle.transport.conn.port.setsockopt(  # type: ignore[attr-defined]
                socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.vehicle.add_listener(self._on_vehicle)
        self.client = MissionClient(self.vehicle, target_system=self.sysid, target_component=1)
        self.swarm = MavConnection(
            SwarmTransport(opts.swarm_bind, opts.swarm_peers, opts.swarm_link, opts.index),
            system_id=self.sysid, component_id=COMPANION_COMPONENT, signing=opts.signing)
        self.swarm.add_listener(self._on_swarm)
        self.sender = ObservationSender(self.swarm.mav, observer=self.sysid)
        self.vehicle_rx = ObservationReceiver(grid_size=(sc.grid.nx, sc.grid.ny))
        self.swarm_rx = ObservationReceiver(grid_size=(sc.grid.nx, sc.grid.ny))

    # ------------------------------------------------------------------ restore

    def _restore(self, records: list[dict[str, Any]]) -> None:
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
                self.plan = [(int(x), int(y)) for x, y in rec["p"]]
                self.flown = float(rec["f"])
        if records:
            self.resumed = True
            visits = self.report.flight.visits
            if visits:
                cells = [v.cell for v in visits]
                self.flown = sum(step_length(a, b) for a, b in zip(cells, cells[1:],
                                                                   strict=False))
                if cells[-1] in self.plan:
                    self.plan = self.plan[self.plan.index(cells[-1]):]
                else:
                    self.plan = [cells[-1]]
                self._passed = set(cells[:-1])
            self.log.info("resumed from the state log: %d observations, %d visits",
                          self.store.total, len(visits))

    def _persist(self, record: dict[str, Any]) -> None:
        if self.statelog is not None:
            self.statelog.append(record)

    # ------------------------------------------------------------------ messages

    def _on_vehicle(self, msg: Any) -> None:
        if self.tlog is not None:
            self.tlog.write(bytes(msg.get_msgbuf()))
        if msg.get_srcSystem() != self.sysid:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self.last_heartbeat = time.monotonic()
            self.vehicle_armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.was_armed |= self.vehicle_armed
            self.vehicle_mode = int(msg.custom_mode)
        elif kind == "MISSION_CURRENT":
            self.mission_state = int(getattr(msg, "mission_state", 0))
        elif kind == "GLOBAL_POSITION_INT":
            self.position_e7 = (int(msg.lat), int(msg.lon))
            self._clock.append((time.monotonic(), int(msg.time_boot_ms) / 1000.0))
        elif kind == "TUNNEL":
            ptype = int(msg.payload_type)
            if ptype == PAYLOAD_TYPE_OBSERVATION:
                obs = self.vehicle_rx.handle_message(msg)
                if obs is not None and obs.observer == self.sysid:
                    self._own_report(obs)
            elif ptype == ls.PAYLOAD_TYPE_LOCKSTEP:
                try:
                    m = ls.decode(bytes(msg.payload)[:int(msg.payload_length)])
                except ValueError:
                    return
                if (isinstance(m, ls.Step) and m.sysid == self.sysid
                        and (self.step is None or m.step >= self.step.step)):
                    self.step = m
                    visits = self.report.flight.visits
                    if (m.state in (ls.STATE_AT_CENTRE, ls.STATE_DONE) and visits
                            and visits[-1].cell == m.cell):
                        # the exact simulated time of the visit (reports carry ms)
                        v = visits[-1]
                        visits[-1] = Visit(m.time_s, v.cell, v.sensed)

    def _on_swarm(self, msg: Any) -> None:
        if msg.get_type() != "TUNNEL" or msg.get_srcSystem() == self.sysid:
            return
        ptype = int(msg.payload_type)
        if ptype == PAYLOAD_TYPE_OBSERVATION:
            obs = self.swarm_rx.handle_message(msg)
            if obs is not None:
                self._learn(obs, "shared")
        elif ptype == ls.PAYLOAD_TYPE_DIGEST:
            try:
                d = ls.decode(bytes(msg.payload)[:int(msg.payload_length)])
            except ValueError:
                return
            if isinstance(d, ls.Digest):
                self._peer_seen[d.sender] = time.monotonic()
                self._peer_digest[d.sender] = {o: (n, c) for o, n, c in d.held}
                self._answer_digest(d)

    def _answer_digest(self, d: ls.Digest) -> None:
        """Resend what a peer lacks, to that peer only. Each observer's own agent answers
        for its reports; for an observer whose agent has gone silent, the live agent with
        the lowest system id does. So a digest brings each missing report once."""
        now = time.monotonic()
        live = {s for s, t in self._peer_seen.items() if now - t < PEER_SILENT_S}
        live.add(self.sysid)
        held = {o: (n, c) for o, n, c in d.held}
        mine = []
        for obs in self.store.missing_for(held, limit=RESEND_LIMIT * 4):
            if obs.observer == self.sysid or (obs.observer not in live
                                               and self.sysid == min(live - {d.sender})):
                mine.append(obs)
            if len(mine) >= RESEND_LIMIT:
                break
        if not mine:
            return
        transport = self.swarm.transport
        peer = (self.opts.swarm_bind[0], self._swarm_base + d.sender - 1)
        transport.only = peer  # type: ignore[attr-defined]
        try:
            for obs in mine:
                self.sender.send_observation(
                    Observation(obs.observer, obs.seq, obs.time_ms, obs.cells, KIND_SHARED))
        finally:
            transport.only = None  # type: ignore[attr-defined]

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
                    for cell in self._between(visits[-1].cell, centre):
                        self._add_visit(Visit(t, cell, ()))
                self._add_visit(Visit(t, centre, obs.cells))
                self._advance_to(centre)
        if new is not None:  # relay to the swarm once, as the same (observer, seq)
            self.sender.send_observation(
                Observation(obs.observer, obs.seq, obs.time_ms, obs.cells, KIND_SHARED))

    def _add_visit(self, visit: Visit) -> None:
        self.report.flight.visits.append(visit)
        self._persist({"r": "visit", "t": visit.time_s, "c": list(visit.cell),
                       "s": [[x, y, int(o)] for (x, y), o in visit.sensed]})

    def _between(self, a: Cell, b: Cell) -> list[Cell]:
        """Cells strictly between two visited centres: along the plan, else a straight line."""
        if max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= 1:
            return []
        if a in self.plan and b in self.plan and self.plan.index(a) < self.plan.index(b):
            return self.plan[self.plan.index(a) + 1:self.plan.index(b)]
        out = []
        x, y = a
        while max(abs(x - b[0]), abs(y - b[1])) > 1:
            x += (b[0] > x) - (b[0] < x)
            y += (b[1] > y) - (b[1] < y)
            out.append((x, y))
        return out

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

    def _advance_to(self, cell: Cell) -> None:
        """The vehicle reached `cell`'s centre: move along the plan (count what was flown)."""
        if cell == self.plan[0] or cell in self._passed:
            return
        if cell in self.plan:
            k = self.plan.index(cell)
            for a, b in zip(self.plan[:k], self.plan[1:k + 1], strict=True):
                self.flown += step_length(a, b)
                self._passed.add(a)
            self.plan = self.plan[k:]
        else:  # off plan (e.g. a foreign mission): count the straight step
            self.flown += math.hypot(cell[0] - self.plan[0][0], cell[1] - self.plan[0][1])
            self._passed.add(self.plan[0])
            self.plan = [cell]

    # ------------------------------------------------------------------ commands

    def _command(self, command: int, *params: float, timeout: float = 5.0) -> bool:
        p = list(params) + [0.0] * (7 - len(params))
        deadline = time.monotonic() + timeout
        attempt = 0
        while time.monotonic() < deadline:
            self.vehicle.mav.command_long_send(self.sysid, 1, command, attempt % 256, *p)
            attempt += 1
            ack = self.vehicle.recv_match(
                lambda m: m.get_type() == "COMMAND_ACK" and int(m.command) == command,
                timeout=0.5)
            if ack is not None:
                return int(ack.result) == 0
        return False

    def _start_mission(self) -> bool:
        if not self._command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0):
            self.log.warning("vehicle refused to arm")
            return False
        return self._command(MAV_CMD_DO_SET_MODE, float(1 | MAV_MODE_FLAG_SAFETY_ARMED),
                             PX4_MAIN_AUTO, PX4_SUB_MISSION)

    # ------------------------------------------------------------------ planning

    def _origin(self) -> tuple[Cell, float, list[Cell]]:
        """(plan origin, flown at origin, cells kept before it)."""
        st = self.step
        if self.opts.lockstep and st is not None:
            if st.state == ls.STATE_FLYING and st.next_cell[0] >= 0:
                self._advance_to(st.cell)
                return st.next_cell, self.flown + step_length(st.cell, st.next_cell), [st.cell]
            self._advance_to(st.cell)
            return st.cell, self.flown, []
        pos = self._grid_position()
        if pos is not None and self.vehicle_armed:
            k, dist = self._segment_at(pos)
            if k is not None and dist <= 0.75:
                self._advance_to(self.plan[k])
                if len(self.plan) > 1:
                    # plan from the cell the vehicle will be flying to once the new mission
                    # is up (it flies on meanwhile): at least the next one
                    ahead = self._cells_ahead(pos)
                    j = 1
                    run = 0.0
                    while j + 1 < len(self.plan) and run + step_length(
                            self.plan[j - 1], self.plan[j]) < ahead:
                        run += step_length(self.plan[j - 1], self.plan[j])
                        j += 1
                    head = self.plan[:j]
                    flown = self.flown + sum(step_length(a, b) for a, b in
                                             zip(self.plan[:j], self.plan[1:j + 1], strict=True))
                    return self.plan[j], flown, head
                return self.plan[0], self.flown, []
            # off the known plan (a restart, a foreign mission): plan from the cell below
            cell = (min(max(int(math.floor(pos[0])), 0), self.opts.scenario.grid.nx - 1),
                    min(max(int(math.floor(pos[1])), 0), self.opts.scenario.grid.ny - 1))
            self._advance_to(cell)
            return cell, self.flown, []
        if len(self.plan) > 1 and self.vehicle_armed:
            nxt = self.plan[1]
            return nxt, self.flown + step_length(self.plan[0], nxt), [self.plan[0]]
        return self.plan[0], self.flown, []

    def _cells_ahead(self, pos: tuple[float, float]) -> float:
        """Cells the vehicle flies, from its last centre, while a replan and its upload
        run (their recent wall time, times the vehicle's simulated-time rate)."""
        rate = 1.0
        if len(self._clock) >= 2:
            (w0, b0), (w1, b1) = self._clock[0], self._clock[-1]
            if w1 - w0 > 0.2:
                rate = max((b1 - b0) / (w1 - w0), 0.0)
        cells_per_s = self.spec.speed_mps / self.opts.scenario.grid.cell_size_m
        c = self.plan[0]
        done = math.hypot(pos[0] - c[0] - 0.5, pos[1] - c[1] - 0.5)
        return done + self._latency_estimate * rate * cells_per_s

    def _grid_cell(self) -> Cell | None:
        pos = self._grid_position()
        if pos is None:
            return None
        return (int(math.floor(pos[0])), int(math.floor(pos[1])))

    def _grid_position(self) -> tuple[float, float] | None:
        if self.position_e7 is None:
            return None
        u, v = self.georef.latlon_to_grid(self.position_e7[0] / 1e7, self.position_e7[1] / 1e7)
        return float(u), float(v)

    def _segment_at(self, pos: tuple[float, float]) -> tuple[int | None, float]:
        """Index k of the plan edge plan[k] -> plan[k+1] nearest the vehicle, and how far."""
        if len(self.plan) == 1:
            c = self.plan[0]
            return 0, math.hypot(pos[0] - c[0] - 0.5, pos[1] - c[1] - 0.5)
        return nearest_edge(self.plan, pos)

    def replan(self, trigger: str, first: bool = False) -> bool:
        """Plan from the current belief; upload if the path changed. True if the vehicle
        holds a valid mission for the current belief afterwards."""
        t0 = time.monotonic()
        since = self.dirty_since if self.dirty_since else t0   # the triggering observation
        origin, flown_at, head = self._origin()
        req = self.planner.request(origin, self.spec.goal, self.trip_l_min, flown_at)
        choice = self.planner.plan(self.belief.danger(), [req])[0]
        path = choice.chosen.path
        t1 = time.monotonic()
        new_plan = head + path
        changed = first or new_plan != self.plan
        if not first and origin == self.spec.goal:
            changed = False   # arriving: the ending (land, loiter, RTL) is already flying
        self.plan = new_plan
        self._persist({"r": "plan", "p": [list(c) for c in self.plan], "f": self.flown})
        uploaded = False
        ok = True
        if changed:
            ok = self._upload(path, include_takeoff=first)
            uploaded = ok
        t2 = time.monotonic()
        rec = ReplanRecord(trigger, t0, (t1 - t0) * 1e3, (t2 - t1) * 1e3,
                           (t2 - since) * 1e3, choice.chosen.w, choice.budget, uploaded)
        if uploaded and not first:
            self._latency_estimate += 0.3 * ((t2 - t0) - self._latency_estimate)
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
        build = build_mission(self.opts.scenario, self.uav_id, path,
                              autopilot=self.opts.autopilot, include_takeoff=include_takeoff)
        for attempt in range(3):
            try:
                self.client.upload(build.items)
                if not include_takeoff:
                    self.client.set_current(build.first_waypoint_seq
                                            + self._waypoint_ahead(path, build.waypoint_cells))
                self.mission_items = build.items
                self.mission_count += 1
                self.report.uploads += 1
                self._save_mission(build.items)
                return True
            except MissionError as exc:
                self.report.upload_failures += 1
                self.log.warning("upload attempt %d failed: %s", attempt + 1, exc)
        return False

    def _waypoint_ahead(self, path: list[Cell], waypoints: list[Cell]) -> int:
        """Index of the first waypoint the vehicle has not passed yet (real time only: the
        vehicle flew on while the mission went up, so the first one may be behind it)."""
        if self.opts.lockstep or len(waypoints) < 2:
            return 0
        pos = self._grid_position()
        if pos is None:
            return 0
        best_j, best_d = nearest_edge(path, pos)
        if best_j is None or best_d > 0.75:
            return 0
        index = {c: i for i, c in enumerate(path)}
        for k, cell in enumerate(waypoints):
            if index.get(cell, -1) > best_j:
                return k
        return len(waypoints) - 1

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
        self.vehicle.recv(timeout)
        # drain what is queued, but never for long: a vehicle streams telemetry forever
        self._drained = False
        for _ in range(PUMP_BATCH):
            if self.vehicle.recv(0.0) is None:
                self._drained = True
                break
        for _ in range(PUMP_BATCH):
            if self.swarm.recv(0.0) is None:
                break
        now = time.monotonic()
        if now - self._last_digest > DIGEST_PERIOD_S:
            self._send_digest()
            self.vehicle.mav.heartbeat_send(18, 8, 0, 0, 4)  # onboard controller, invalid AP

    def _send_digest(self) -> None:
        self._last_digest = time.monotonic()
        for payload in ls.encode_digests(ls.Digest(self.sysid, self.store.digest())):
            n, data = ls.tunnel_fields(payload)
            self.swarm.mav.tunnel_send(0, 0, ls.PAYLOAD_TYPE_DIGEST, n, data)

    def _wait_vehicle(self) -> bool:
        while not self.stop_event.is_set():
            self._pump(0.05)
            if self.last_heartbeat:
                return True
        return False

    @property
    def vehicle_lost(self) -> bool:
        """No HEARTBEAT for 3 s although everything the link held has been read."""
        return (bool(self.last_heartbeat) and self._drained
                and time.monotonic() - self.last_heartbeat > HEARTBEAT_LOST_S)

    @property
    def finished(self) -> bool:
        return self.report.done or self.report.lost

    def _check_done(self) -> None:
        st = self.step
        if self.opts.lockstep and st is not None:
            if st.state == ls.STATE_DONE:
                self.report.done = True
            elif st.state == ls.STATE_LOST:
                self.report.lost = True
        elif self.plan[0] == self.spec.goal and (
                self.mission_state == MISSION_STATE_COMPLETE or len(self.plan) == 1):
            self.report.done = True
        elif ((self.mission_state == MISSION_STATE_COMPLETE
               or (self.was_armed and not self.vehicle_armed)) and self.mission_items
              and self._grid_cell() == self.spec.goal):
            # the vehicle says it is done at the goal, but reports went missing on the way:
            # what it flew is the rest of the plan
            visits = self.report.flight.visits
            filled = 0
            if visits:
                for cell in self._between(visits[-1].cell, self.spec.goal) + [self.spec.goal]:
                    if cell != visits[-1].cell:
                        self._add_visit(Visit(visits[-1].time_s, cell, ()))
                        filled += 1
            self.log.warning("mission complete at the goal; %d cells without a sensor report "
                             "filled in from the plan", filled)
            self.report.done = True
        if self.vehicle_lost and not self.report.done:
            self.report.lost = True
            self.log.warning("vehicle %d lost: no heartbeat for %.0f s", self.sysid,
                             HEARTBEAT_LOST_S)

    def run(self) -> None:
        try:
            self._run()
        except Exception:
            self.log.exception("agent failed")
            raise
        finally:
            self.close()

    def _run(self) -> None:
        if not self._wait_vehicle():
            return
        # the agent needs positions and progress, not a 50 Hz attitude stream
        for msg_id, interval_us in TELEMETRY_INTERVALS:
            self._command(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), float(interval_us),
                          timeout=1.0)
        if self.resumed and self.vehicle_armed:
            # a restart in flight: read back what the vehicle flies, then plan on from here
            try:
                self.mission_items = self.client.download()
                self.log.info("resumed: vehicle flies a mission of %d items",
                              len(self.mission_items))
            except MissionError as exc:
                self.log.warning("could not read back the mission: %s", exc)
            self.dirty = True
            self.dirty_trigger = "restart"
        else:
            if not self.replan("initial", first=True):
                self.log.error("initial upload failed; retrying")
                while not self.stop_event.is_set() and not self.replan("initial", first=True):
                    self._pump(0.5)
            if not self._start_mission():
                self.log.error("could not start the mission")
        while not self.stop_event.is_set():
            self._pump(0.01)
            self._check_done()
            if self.finished and not self.opts.lockstep:
                break
            if self.opts.lockstep:
                st = self.step
                if st is None or st.step <= self.step_acked:
                    if self.finished:
                        break  # the last step (done or lost) is acknowledged
                    continue
                if self.store.total < st.total_reports:
                    if self._step_wait_since is None:
                        self._step_wait_since = time.monotonic()
                    waited = time.monotonic() - self._step_wait_since
                    if not (self.finished and waited > FINISHED_WAIT_S):
                        # wait for the swarm; once a report seems lost, ask for what is
                        # missing more often than the periodic digest does
                        if (waited > LOCKSTEP_LOSS_S
                                and time.monotonic() - self._last_digest > LOCKSTEP_DIGEST_S):
                            self._send_digest()
                        continue
                self._step_wait_since = None
                if self.dirty and not self.finished:
                    self.dirty = False
                    if not self.replan(self.dirty_trigger):
                        self.dirty = True
                        continue
                self.dirty = False
                payload = ls.encode_ack(ls.Ack(st.step))
                n, data = ls.tunnel_fields(payload)
                self.vehicle.mav.tunnel_send(self.sysid, 1, ls.PAYLOAD_TYPE_LOCKSTEP, n, data)
                self.step_acked = st.step
            elif self.dirty and self.vehicle_armed and not self.finished:
                self.dirty = False
                if not self.replan(self.dirty_trigger):
                    self.dirty = True   # retried on the next pass; the old mission stays
        # the vehicle is done (or lost), but this agent stays in the swarm: it keeps
        # receiving and answering digests until the whole fleet is done, then makes sure
        # its peers hold what it holds before leaving
        while not self.stop_event.is_set() and not self.fleet_done.is_set():
            self._pump(0.05)
        start = time.monotonic()
        end = start + FINAL_SYNC_S
        while time.monotonic() < end and not self.stop_event.is_set():
            self._pump(0.02)
            if time.monotonic() - self._last_digest > LOCKSTEP_DIGEST_S:
                self._send_digest()
            if self._converged(since=start):
                break

    def _converged(self, since: float) -> bool:
        """Every peer heard from lately has sent, since `since`, a digest of exactly what
        this agent holds."""
        mine = {o: (n, c) for o, n, c in self.store.digest()}
        now = time.monotonic()
        peers = [s for s, t in self._peer_seen.items() if now - t < PEER_SILENT_S]
        return all(self._peer_seen[s] > since and self._peer_digest.get(s) == mine
                   for s in peers)

    def close(self) -> None:
        self.report.belief_state = [[int(x), int(y), s] for (x, y), s in
                                    ((c, int(o)) for c, o in self.belief.observed_cells())]
        for closer in (self.vehicle.close, self.swarm.close):
            try:
                closer()
            except Exception:  # pragma: no cover - closing never matters more than the run
                log.debug("close failed", exc_info=True)
        if self.tlog is not None:
            self.tlog.close()
        if self.statelog is not None:
            self.statelog.close()


__all__ = ["Agent", "AgentOptions", "AgentReport", "ReplanRecord"]
