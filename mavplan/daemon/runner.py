"""`mavplan replan`: run one agent per UAV (one thread each) until stopped or done."""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mavlink_bridge.link import LinkConfig
from mavlink_bridge.signing import SigningConfig
from mavplan.daemon.agent import Agent, AgentOptions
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
    autopilot: str = "px4"


class FleetDaemon:
    def __init__(self, opts: DaemonOptions) -> None:
        self.opts = opts
        n = len(opts.scenario.fleet.uavs)
        swarm = [(opts.host, opts.swarm_port + i) for i in range(n)]
        self.agents: list[Agent] = []
        for i in range(n):
            self.agents.append(Agent(AgentOptions(
                scenario=opts.scenario, index=i, run=opts.run,
                vehicle_url=f"udpin:{opts.host}:{opts.connect_base + i}",
                swarm_bind=swarm[i], swarm_peers=[p for k, p in enumerate(swarm) if k != i],
                lockstep=opts.lockstep, signing=opts.signing, swarm_link=opts.swarm_link,
                state_dir=opts.state_dir, missions_dir=opts.missions_dir,
                tlog_dir=opts.tlog_dir, autopilot=opts.autopilot)))
        self.threads: list[threading.Thread] = []
        self.started = 0.0

    def start(self) -> FleetDaemon:
        from mission_planner.search import warm_up

        log.info("search kernels ready in %.2f s", warm_up())  # before any agent needs them
        self.started = time.monotonic()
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
        s = f"{done}/{n} arrived, {lost} lost, {replans} replans"
        if self.opts.lockstep:
            s += f", step {steps}, t={t:.1f} s"
        return s

    def wait(self, status: Callable[[str], None] | None = None, period: float = 1.0,
             timeout: float | None = None) -> bool:
        end = None if timeout is None else time.monotonic() + timeout
        last = 0.0
        while not self.done:
            if all(a.finished or not t.is_alive() for a, t in zip(self.agents, self.threads,
                                                                   strict=True)):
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
                "uploads": r.uploads, "upload_failures": r.upload_failures,
                "replans": [asdict(x) for x in r.replans],
                "visits": [{"t": v.time_s, "cell": list(v.cell),
                            "sensed": [[x, y, int(o)] for (x, y), o in v.sensed]}
                           for v in r.flight.visits],
                "belief": r.belief_state,
                "swarm": asdict(a.swarm.transport.stats),  # type: ignore[attr-defined]
                "observations_held": a.store.total,
                "receiver": {"vehicle": asdict(a.vehicle_rx.stats),
                             "swarm": asdict(a.swarm_rx.stats)},
            })
        return {"scenario": self.opts.scenario.name, "lockstep": self.opts.lockstep,
                "wall_s": time.monotonic() - self.started, "uavs": uavs}


def write_json_atomic(path: Path, doc: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", "utf-8")
    os.replace(tmp, path)
