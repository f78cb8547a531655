"""Shared helpers for mavlink_bridge tests: missions, in-process vehicles."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from mavlink_bridge.connection import MavConnection
from mavlink_bridge.link import LinkConfig, SimEndpoint, SimScheduler, sim_pair
from mavlink_bridge.mission_client import MissionClient, MissionTiming
from mavlink_bridge.testing import FakeVehicle
from mission_planner.mission_items import MissionItem, renumber


def make_mission(n: int, salt: int = 0, mission_type: int = 0) -> list[MissionItem]:
    items = [MissionItem(i, 6, 16 if i else 22, 0, 1, 0.0, 2.0, 0.0, math.nan,
                         473977420 + 1000 * i + salt, 85455940 + 37 * i - salt, 20.0 + 0.5 * i,
                         mission_type)
             for i in range(n)]
    return renumber(items)


@dataclass
class SimRig:
    sched: SimScheduler
    gcs_end: SimEndpoint
    veh_end: SimEndpoint
    gcs: MavConnection
    veh: MavConnection
    vehicle: FakeVehicle
    client: MissionClient


def sim_rig(config: LinkConfig | None = None, flavour: str = "px4", timing=None,
            gcs_signing=None, veh_signing=None, **vehicle_kw) -> SimRig:
    sched, a, b = sim_pair(config or LinkConfig())
    gcs = MavConnection(a, 245, 190, signing=gcs_signing)
    veh = MavConnection(b, 1, 1, signing=veh_signing)
    vehicle = FakeVehicle(veh, flavour=flavour, **vehicle_kw)
    vehicle.attach_sim(b)
    client = MissionClient(gcs, 1, 1, timing or MissionTiming())
    return SimRig(sched, a, b, gcs, veh, vehicle, client)




MAVSDK_AUTOPILOT = Path(__file__).with_name("mavsdk_autopilot.py")


@dataclass
class MavsdkAutopilot:
    """MAVSDK's MissionRawServer in a child process, sending to ``port`` on 127.0.0.1.

    ``crashes`` lists how each earlier child ended (its return code and the end of its
    log) when it died on its own; ``restart`` starts a new one.
    """

    port: int
    log_dir: Path
    proc: subprocess.Popen[str] | None = None
    crashes: list[str] = field(default_factory=list)

    def start(self) -> MavsdkAutopilot:
        log = open(self.log_dir / f"mavsdk-{len(self.crashes)}.log", "w")  # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, str(MAVSDK_AUTOPILOT), str(self.port)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=log, text=True)
        log.close()
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        assert line.strip() == "ready", f"MAVSDK autopilot did not start: {line!r}"
        return self

    def dead(self) -> bool:
        return self.proc is None or self.proc.poll() is not None

    def restart(self) -> None:
        assert self.proc is not None
        tail = (self.log_dir / f"mavsdk-{len(self.crashes)}.log").read_text()[-300:]
        self.crashes.append(f"exit {self.proc.returncode}: ...{tail}")
        self._close_pipes()
        self.start()

    def stop(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._close_pipes()

    def _close_pipes(self) -> None:
        assert self.proc is not None
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None and not pipe.closed:
                pipe.close()
