"""Shared helpers for mavlink_bridge tests: missions, in-process vehicles."""

from __future__ import annotations

import math
from dataclasses import dataclass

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


