"""Replanning and the flight lifecycle against a vehicle stand-in (no sockets)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.mission_client import MissionTransferError
from mavlink_bridge.observations import Observation
from mavplan.daemon.autopilots.ardupilot import ArduPilotAdapter
from mavplan.daemon.autopilots.px4 import Px4Adapter
from mavplan.daemon.knowledge import Knowledge
from mavplan.daemon.lifecycle import FlightLifecycle
from mavplan.daemon.plan_slots import PlanSlots
from mavplan.daemon.replanner import Replanner
from mavplan.daemon.report import AgentReport
from mavplan.daemon.sensors import make_sensor
from mavplan.daemon.tracker import PlanTracker, TimeRate
from mavplan.daemon.vehicle import VehicleState
from mission_planner.metrics import Flight
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import PlannerConfig, load_scenario
from mission_planner.simulate import RunConfig

SC = load_scenario("small")
SPEC = SC.fleet.uavs[1]   # (0, 6) -> (15, 6): the straight route crosses the agents at x=8


class FakeClient:
    def __init__(self, refuse: list[int] | None = None) -> None:
        self.uploads: list[list[MissionItem]] = []
        self.current: list[int] = []
        self.refuse = list(refuse or [])

    def upload(self, items: list[MissionItem]) -> None:
        if self.refuse:
            raise MissionTransferError("upload", self.refuse.pop(0), "refused")
        self.uploads.append(list(items))

    def download(self) -> list[MissionItem]:
        return self.uploads[-1]

    def set_current(self, seq: int) -> None:
        self.current.append(seq)


class FakeVehicle:
    def __init__(self, client: FakeClient) -> None:
        self.url = "fake:"
        self.sysid = 2
        self.state = VehicleState(sysid=2, armed=True, was_armed=True)
        self.time_rate = TimeRate()
        self.client = client
        self.lost = False


class Parts:
    def __init__(self, adapter: Px4Adapter | ArduPilotAdapter, config: RunConfig,
                 lockstep: bool = True, refuse: list[int] | None = None,
                 missions: Path | None = None) -> None:
        self.client = FakeClient(refuse)
        self.vehicle = FakeVehicle(self.client)
        self.report = AgentReport(SPEC.id, 2, Flight(SPEC.id))
        self.tracker = PlanTracker(SPEC.start, (SC.grid.nx, SC.grid.ny))
        self.knowledge = Knowledge(SC, 2, self.report.flight, self.tracker)
        self.pumped = 0
        self.flight = FlightLifecycle(
            SC, SPEC, self.vehicle, self.report, self.knowledge, self.tracker,  # type: ignore[arg-type]
            autopilot=adapter.flavour, lockstep=lockstep, ready_timeout=5.0,
            pump=self.pump, stopped=lambda: False)
        self.flight.adapter = adapter
        self.replanner = Replanner(
            SC, SPEC, config, self.vehicle, self.flight, self.knowledge,  # type: ignore[arg-type]
            self.tracker, self.report, lockstep=lockstep, ready_timeout=5.0, pump=self.pump,
            stopped=lambda: False, missions_dir=missions)

    def pump(self, seconds: float) -> None:
        self.pumped += 1


FIXED = RunConfig(PlannerConfig(w=0.0))    # shortest path, danger ignored


def test_first_mission_takes_off_and_is_verified_on_ardupilot(tmp_path: Path) -> None:
    p = Parts(ArduPilotAdapter(), FIXED, missions=tmp_path)
    assert p.replanner.first_mission()
    items = p.client.uploads[0]
    assert items[1].command == mavlink.MAV_CMD_NAV_TAKEOFF
    assert p.report.replans == [] and p.report.uploads == 1
    assert p.tracker.plan[0] == SPEC.start and p.tracker.plan[-1] == SPEC.goal
    assert (tmp_path / "uav2_001.plan").is_file()


def test_reconfigure_then_replan_applies_the_new_config() -> None:
    p = Parts(Px4Adapter(), FIXED)
    p.flight.started = True
    assert p.replanner.first_mission()
    p.flight.step = ls.Step(step=3, sysid=2, state=ls.STATE_AT_CENTRE, cell=(2, 6),
                            next_cell=(-1, -1), time_s=6.0, total_reports=3)
    straight = list(p.tracker.plan)
    assert all(y == 6 for _, y in straight)
    p.knowledge.learn(Observation(1, 0, 0, (((8, 6), True),)), "shared")
    assert p.replanner.replan("obs")                 # w = 0: danger still ignored
    assert p.report.uploads == 1 and not p.report.replans[-1].uploaded
    cfg = p.replanner.config
    p.replanner.reconfigure(replace(cfg, planner=replace(cfg.planner, w=1.0)))
    assert p.replanner.config.planner.w == 1.0
    assert p.replanner.replan("param")
    rec = p.report.replans[-1]
    assert rec.trigger == "param" and rec.uploaded and rec.w == 1.0
    assert (8, 6) not in p.tracker.plan and p.tracker.plan[0] == (2, 6)
    # PX4: the item to fly to is marked current in the upload and confirmed by set current
    marked = [it.seq for it in p.client.uploads[-1] if it.current]
    assert marked == p.client.current[-1:]


def test_storage_not_ready_is_retried_not_counted() -> None:
    p = Parts(ArduPilotAdapter(), FIXED, refuse=[mavlink.MAV_MISSION_NO_SPACE])
    assert p.replanner.first_mission()
    assert p.report.upload_failures == 0 and p.pumped > 0 and len(p.client.uploads) == 1


def test_refused_uploads_fail_after_the_attempts() -> None:
    p = Parts(Px4Adapter(), FIXED, refuse=[mavlink.MAV_MISSION_ERROR] * 3)
    assert not p.replanner.first_mission()
    assert p.report.upload_failures == 3 and p.replanner.mission is None


def test_lockstep_done_and_lost_come_from_the_step() -> None:
    p = Parts(Px4Adapter(), FIXED)
    p.replanner.first_mission()
    p.flight.step = ls.Step(step=9, sysid=2, state=ls.STATE_LOST, cell=(5, 6),
                            next_cell=(-1, -1), time_s=20.0, total_reports=9)
    p.flight.check_done(True)
    assert p.report.lost and not p.report.done


def test_no_heartbeat_fails_naming_the_vehicle() -> None:
    p = Parts(Px4Adapter(), FIXED)
    p.flight.fail("no HEARTBEAT in 5 s")
    assert p.report.error == "uav 2 (vehicle fake:, system 2): no HEARTBEAT in 5 s"


class RecordingVehicle(FakeVehicle):
    def __init__(self) -> None:
        super().__init__(FakeClient())
        self.intervals: dict[int, int] = {}

    def set_message_interval(self, msg_id: int, interval_us: int) -> bool:
        self.intervals[msg_id] = interval_us
        return True


def _asked_for(lockstep: bool) -> dict[int, int]:
    p = Parts(Px4Adapter(), FIXED, lockstep=lockstep)
    vehicle = RecordingVehicle()
    p.flight.vehicle = vehicle  # type: ignore[assignment]
    p.flight.ask_for_telemetry(make_sensor("vehicle", SC, 2, 0, 0))
    return vehicle.intervals


def test_lockstep_asks_for_positions_and_status_once_a_second() -> None:
    """In lockstep the STEPs say where the vehicle is: the streams go down to 1 Hz."""
    asked = _asked_for(lockstep=True)
    for mid in (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
        assert asked[mid] == 1_000_000
    real_time = _asked_for(lockstep=False)
    assert real_time[mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] == 200_000
    assert mavlink.MAVLINK_MSG_ID_SYS_STATUS not in real_time   # PX4's own rate


def test_a_replan_waiting_for_a_planning_slot_plans_with_what_arrived_meanwhile() -> None:
    p = Parts(Px4Adapter(), RunConfig(PlannerConfig(w=1.0)), lockstep=False)
    p.flight.started = True
    assert p.replanner.first_mission()
    hostile = p.tracker.plan[len(p.tracker.plan) // 2]   # on the way: an agent there
    slots = PlanSlots(1)
    assert slots.acquire(lambda: None)        # another agent is planning
    p.replanner.slots = slots

    def pump(seconds: float) -> None:         # the agent reads its links while it waits
        p.pumped += 1
        if p.pumped == 3:
            p.knowledge.learn(Observation(1, 0, 0, ((hostile, True),)), "shared")
            slots.release()                   # the other agent is done

    p.replanner.pump = pump
    assert p.replanner.replan("obs")
    assert p.pumped == 3
    assert not p.knowledge.dirty              # what arrived while waiting is planned for
    assert p.report.replans[-1].uploaded and hostile not in p.tracker.plan
    assert slots.acquire(lambda: None)        # and the slot was given back
