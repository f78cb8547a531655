"""`mavplan replan`: run one agent per UAV (one thread each) until stopped or done.

A process runs every UAV of the scenario, or only some (`--uav`): several processes, one
per companion computer, then form one swarm over the addresses of `swarm_plan`.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.link import LinkConfig
from mavlink_bridge.signing import SigningConfig
from mavplan.daemon.agent import Agent, AgentOptions
from mavplan.daemon.comms_link import LockstepComms
from mavplan.daemon.ground import GroundLink
from mavplan.daemon.plan_slots import PlanSlots, default_slots
from mission_planner.errors import InputError
from mission_planner.scenario import Scenario
from mission_planner.simulate import RunConfig

log = logging.getLogger(__name__)


@dataclass
class DaemonOptions:
    scenario: Scenario
    run: RunConfig
    connect_base: int = 14540
    swarm_port: int = 15540
    host: str = "127.0.0.1"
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
    vehicles: dict[int, str] = field(default_factory=dict)    # UAV id -> connection URL
    uavs: list[int] = field(default_factory=list)              # run only these (all if empty)
    swarm_bind: tuple[str, int] | None = None                  # first local agent's address
    peers: dict[int, tuple[str, int]] = field(default_factory=dict)  # UAV id -> address
    gcs: list[str] = field(default_factory=list)               # ground link URLs (--gcs)


@dataclass(frozen=True)
class SwarmPlan:
    """Where each local agent binds, and every swarm member's address by agent id."""

    binds: dict[int, tuple[str, int]]      # scenario index -> bind address
    members: dict[int, tuple[str, int]]    # agent id (index + 1) -> address to send to


def swarm_plan(opts: DaemonOptions) -> SwarmPlan:
    """The swarm's addresses.

    Local agents bind `swarm_bind` (then its port + 1, ...) or, by default,
    host:swarm_port + index. The other members are exactly the `peers` if any are given,
    else every other UAV of the scenario at host:swarm_port + index (several processes on
    one host).

    Raises
    ------
    InputError
        A UAV id of `uavs` or `peers` that the scenario does not have, or a peer that
        runs in this process.
    """
    ids = [u.id for u in opts.scenario.fleet.uavs]
    index = {uid: i for i, uid in enumerate(ids)}
    for flag, chosen in (("--uav", opts.uavs), ("--peer", list(opts.peers)),
                         ("--vehicle", list(opts.vehicles))):
        for uid in chosen:
            if uid not in index:
                raise InputError(f"{flag} {uid}: the scenario has no UAV {uid} (it has "
                                 f"{', '.join(map(str, ids))})")
    local = [index[u] for u in opts.uavs] if opts.uavs else list(range(len(ids)))
    binds: dict[int, tuple[str, int]] = {}
    for j, i in enumerate(local):
        if opts.swarm_bind is not None:
            binds[i] = (opts.swarm_bind[0], opts.swarm_bind[1] + j)
        else:
            binds[i] = (opts.host, opts.swarm_port + i)
    members: dict[int, tuple[str, int]] = {}
    for i, (host, port) in binds.items():
        members[i + 1] = ("127.0.0.1" if host in ("0.0.0.0", "") else host, port)
    for uid, addr in opts.peers.items():
        if index[uid] in binds:
            raise InputError(f"--peer {uid}: UAV {uid} runs in this process (--uav)")
        members[index[uid] + 1] = addr
    if not opts.peers:
        for i in range(len(ids)):
            if i not in binds:
                members[i + 1] = (opts.host, opts.swarm_port + i)
    return SwarmPlan(binds, members)


def _step_listener(comms: LockstepComms, agent: Agent) -> Callable[[Any], None]:
    """Hands every lockstep STEP of the agent's vehicle to the link model."""
    def on_message(msg: Any) -> None:
        if msg.get_type() != "TUNNEL" or int(msg.payload_type) != ls.PAYLOAD_TYPE_LOCKSTEP:
            return
        try:
            m = ls.decode(bytes(msg.payload)[:int(msg.payload_length)])
        except ValueError:
            return
        if isinstance(m, ls.Step) and m.sysid == agent.agent_id:
            comms.post_step(agent.agent_id, m)
    return on_message


class FleetDaemon:
    def __init__(self, opts: DaemonOptions) -> None:
        self.opts = opts
        plan = swarm_plan(opts)
        # one ground socket for every agent of the process (docs/parameters.md)
        self.ground = GroundLink(opts.gcs, opts.signing) if opts.gcs else None
        self.agents: list[Agent] = []
        uavs = opts.scenario.fleet.uavs
        self.comms: LockstepComms | None = None
        if opts.scenario.comms is not None:
            if not opts.lockstep:
                log.warning("the scenario's [comms] link applies in lockstep (--lockstep) "
                            "and in simulate; this real-time run ignores it")
            elif len(plan.binds) != len(uavs):
                raise InputError("--uav: a scenario with a [comms] table runs in lockstep "
                                 "with every UAV in one process (the link model needs "
                                 "every position)")
            else:
                self.comms = LockstepComms(opts.scenario, opts.seed)
        # real time: at most one planner per core (lockstep results do not depend on
        # timing, and its small steps gain nothing from queueing)
        slots = None if opts.lockstep else PlanSlots(default_slots())
        for i, bind in plan.binds.items():
            self.agents.append(Agent(AgentOptions(
                scenario=opts.scenario, index=i, run=opts.run,
                vehicle_url=opts.vehicles.get(uavs[i].id,
                                              f"udpin:{opts.host}:{opts.connect_base + i}"),
                swarm_bind=bind,
                swarm_peers={a: p for a, p in plan.members.items() if a != i + 1},
                lockstep=opts.lockstep, signing=opts.signing, swarm_link=opts.swarm_link,
                state_dir=opts.state_dir, missions_dir=opts.missions_dir,
                tlog_dir=opts.tlog_dir, autopilot=opts.autopilot, sensor=opts.sensor,
                seed=opts.seed, ready_timeout=opts.ready_timeout, ground=self.ground,
                plan_slots=slots)))
        if self.comms is not None:
            for a in self.agents:
                a.swarm.attach_comms(self.comms)
                a.vehicle.on_own_message(_step_listener(self.comms, a))
        self.threads: list[threading.Thread] = []
        self.started = 0.0

    def start(self) -> FleetDaemon:
        from mission_planner.search import warm_up

        log.info("search kernels ready in %.2f s", warm_up())  # before any agent needs them
        self.started = time.monotonic()
        if self.ground is not None:
            self.ground.start()
            log.info("ground link on %s:%d", *self.ground.address)
        for a in self.agents:
            t = threading.Thread(target=a.run, name=f"agent-uav{a.uav_id}", daemon=True)
            t.start()
            self.threads.append(t)
        return self

    def stop(self) -> None:
        for a in self.agents:
            a.stop_event.set()
        for t in self.threads:
            t.join(timeout=5.0)
        if self.ground is not None:
            self.ground.stop()

    @property
    def done(self) -> bool:
        return all(not t.is_alive() for t in self.threads)

    def status_line(self) -> str:
        n = len(self.agents)
        done = sum(a.report.done for a in self.agents)
        lost = sum(a.report.lost for a in self.agents)
        replans = sum(len(a.report.replans) for a in self.agents)
        steps = max((a.step.step for a in self.agents if a.step is not None), default=-1)
        t = max((a.step.time_s for a in self.agents if a.step is not None), default=0.0)
        failed = sum(bool(a.report.error) for a in self.agents)
        s = f"{done}/{n} arrived, {lost} lost, {replans} replans"
        if failed:
            s += f", {failed} failed to start"
        if self.opts.lockstep:
            s += f", step {steps}, t={t:.1f} s"
        return s

    def wait(self, status: Callable[[str], None] | None = None, period: float = 1.0,
             timeout: float | None = None) -> bool:
        end = None if timeout is None else time.monotonic() + timeout
        last = 0.0
        while not self.done:
            if all(a.finished or not t.is_alive() for a, t in zip(self.agents, self.threads,
                                                                   strict=True)) and all(
                    a.peers_finished() for a in self.agents):
                for a in self.agents:
                    a.fleet_done.set()   # final sync, then the agents leave
            if end is not None and time.monotonic() > end:
                return False
            time.sleep(0.05)
            if status is not None and time.monotonic() - last > period:
                last = time.monotonic()
                status(self.status_line())
        return True

    def report(self) -> dict[str, Any]:
        uavs = []
        for a in self.agents:
            r = a.report
            uavs.append({
                "id": r.uav_id, "sysid": r.sysid, "done": r.done, "lost": r.lost,
                "error": r.error, "autopilot": r.autopilot, "sensor": r.sensor,
                "uploads": r.uploads, "upload_failures": r.upload_failures,
                "vehicle_restarts": r.vehicle_restarts,
                "replans": [asdict(x) for x in r.replans],
                "changes": [asdict(x) for x in r.changes],
                "schedule": [c.to_json() for c in a.schedule.records],
                "visits": [{"t": v.time_s, "cell": list(v.cell),
                            "sensed": [[x, y, int(o)] for (x, y), o in v.sensed]}
                           for v in r.flight.visits],
                "belief": r.belief_state,
                "swarm": asdict(a.swarm.transport.stats),
                # what the swarm port dropped: forged, unsigned, replayed, garbled packets
                "swarm_conn": asdict(a.swarm.conn.stats),
                "observations_held": a.store.total,
                "receiver": {"vehicle": asdict(a.sensor.receiver_stats()),
                             "swarm": asdict(a.swarm_rx.stats)},
            })
            if self.comms is not None:
                uavs[-1]["heard"] = [
                    {"t": d.arrival_s, "sent": d.sent_s,
                     "from": _uav_id(self.opts.scenario, d.sender), "seq": d.seq,
                     "sensed": [[x, y, int(o)] for (x, y), o in d.cells]}
                    for d in self.comms.heard(a.agent_id)]
        doc: dict[str, Any] = {"scenario": self.opts.scenario.name,
                               "lockstep": self.opts.lockstep,
                               "wall_s": time.monotonic() - self.started, "uavs": uavs}
        if self.ground is not None:
            t = self.ground.transport
            doc["ground"] = {"sent": t.sent, "received": t.received,
                             "unaddressed": self.ground.unaddressed,
                             "parser": asdict(self.ground.stats)}
        return doc


def _uav_id(scenario: Scenario, agent_id: int) -> int:
    """The UAV id of swarm agent `agent_id` (its position in the fleet + 1)."""
    return scenario.fleet.uavs[agent_id - 1].id


def write_json_atomic(path: Path, doc: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", "utf-8")
    os.replace(tmp, path)
