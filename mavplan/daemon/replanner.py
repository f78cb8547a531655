"""Replanning for one vehicle: belief and position -> path -> mission -> upload while it
flies, then set current so that it flies on from where it is (docs/loop.md).

The replanner holds the planner configuration: a change of w or bound in flight is
`reconfigure(config)` followed by `replan(trigger)`.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from mavlink_bridge import lockstep as ls
from mavlink_bridge.mission_client import MissionError, compare_plans
from mavplan.daemon.knowledge import Knowledge
from mavplan.daemon.lifecycle import FlightLifecycle
from mavplan.daemon.plan_slots import PlanSlots
from mavplan.daemon.report import AgentReport, ReplanRecord
from mavplan.daemon.tracker import PlanTracker, waypoint_ahead
from mavplan.daemon.vehicle import VehicleLink
from mission_planner.mission_builder import MissionBuild, build_mission, home_of, mission_path
from mission_planner.mission_items import MissionItem
from mission_planner.plan_file import make_plan, write_plan
from mission_planner.plans import PathPlan, PlanChoice
from mission_planner.scenario import Cell, Scenario, UavSpec
from mission_planner.simulate import MissionPlanner, RunConfig
from mission_planner.sweep import l_min

log = logging.getLogger(__name__)

UPLOAD_ATTEMPTS = 3
STORAGE_RETRY_S = 1.0      # mission storage not ready (NO_SPACE after boot): retry after this
SLOT_POLL_S = 0.005        # link handling between two looks at the planning slot queue


class Replanner:
    """Plans from the agent's belief and keeps the vehicle's mission in step with it.

    Parameters
    ----------
    scenario, spec : Scenario, UavSpec
        The habitat and this vehicle's UAV.
    config : RunConfig
        The planner configuration (w or bound, sweep step, criterion, search).
    vehicle : VehicleLink
        Where missions are uploaded.
    flight : FlightLifecycle
        The autopilot adapter, the lockstep step, whether the vehicle flies, where it is.
    knowledge, tracker : Knowledge, PlanTracker
        The belief planned from; the plan flown.
    report : AgentReport
        Replans, uploads and upload failures are counted there.
    lockstep : bool
        Plans start at the step's cell (the vehicle is held there).
    ready_timeout : float
        How long mission storage that is not ready yet is retried.
    pump, stopped : callable
        The agent's link handling (seconds) and its stop request.
    missions_dir : Path, optional
        Every uploaded mission is saved there as a QGC .plan.
    slots : PlanSlots, optional
        Shared by the agents of a process in real time: a replan waits for a slot (reading
        its links meanwhile), then plans with everything learned by then.
    """

    def __init__(self, scenario: Scenario, spec: UavSpec, config: RunConfig,
                 vehicle: VehicleLink, flight: FlightLifecycle, knowledge: Knowledge,
                 tracker: PlanTracker, report: AgentReport, *, lockstep: bool,
                 ready_timeout: float, pump: Callable[[float], None],
                 stopped: Callable[[], bool], missions_dir: Path | None = None,
                 slots: PlanSlots | None = None) -> None:
        self.scenario = scenario
        self.spec = spec
        self.vehicle = vehicle
        self.flight = flight
        self.knowledge = knowledge
        self.tracker = tracker
        self.report = report
        self.lockstep = lockstep
        self.ready_timeout = ready_timeout
        self.pump = pump
        self.stopped = stopped
        self.missions_dir = missions_dir
        self.slots = slots
        self.trip_l_min = l_min(spec.start, spec.goal)
        self.planner = MissionPlanner(scenario, config)
        self.mission: MissionBuild | None = None
        self.mission_items: list[MissionItem] = []
        self.mission_count = 0
        self.last_choice: PlanChoice | None = None   # of the last replan
        self._latencies: deque[float] = deque([0.1], maxlen=5)  # s, replan + upload
        self.log = logging.getLogger(f"{__name__}.uav{spec.id}")

    @property
    def config(self) -> RunConfig:
        """The planner configuration the next replan uses."""
        return self.planner.config

    def reconfigure(self, config: RunConfig) -> None:
        """Plan with config from the next replan on (call `replan` to apply it now).

        Parameters
        ----------
        config : RunConfig
            The new run configuration, e.g.
            ``replace(r.config, planner=replace(r.config.planner, w=0.5))``.
        """
        self.planner = MissionPlanner(self.scenario, config)

    def preview(self, config: RunConfig) -> PathPlan:
        """The path a replan now would choose under `config`, without uploading it (what a
        change of settings would have flown otherwise)."""
        origin, flown_at, _ = self._origin()
        planner = MissionPlanner(self.scenario, config)
        req = planner.request(origin, self.spec.goal, self.trip_l_min, flown_at)
        return planner.plan(self.knowledge.belief.danger(), [req])[0].chosen

    def _position_now(self) -> tuple[float, float] | None:
        """The grid position for picking the waypoint ahead (none in lockstep: the vehicle
        is held at the step's cell)."""
        return None if self.lockstep else self.flight.grid_position()

    def _origin(self) -> tuple[Cell, float, list[Cell]]:
        """(plan origin, flown at origin, cells kept before it)."""
        st = self.flight.step
        if self.lockstep and st is not None:
            flying = st.state == ls.STATE_FLYING and st.next_cell[0] >= 0
            o = self.tracker.origin_at_step(st.cell, st.next_cell if flying else None)
        else:
            cells_per_s = self.spec.speed_mps / self.scenario.grid.cell_size_m
            # the slowest recent replan: a vehicle that passes the origin before its new
            # mission is up has to cut across to it
            lead = max(self._latencies) * self.vehicle.time_rate.rate * cells_per_s
            o = self.tracker.origin_at(self.flight.grid_position(), self.flight.flying, lead)
        return o.cell, o.flown, o.head

    def replan(self, trigger: str, first: bool = False) -> bool:
        """Plan from the current belief; upload if the path changed.

        Parameters
        ----------
        trigger : str
            Why (logged and reported), e.g. ``"own obs 1:4"`` or ``"param"``.
        first : bool
            The mission before take-off (with the take-off item; not counted as a replan).

        Returns
        -------
        bool
            True if the vehicle holds a valid mission for the current belief afterwards.
            False, and nothing planned, once the state log could not be written or when
            the agent was stopped while it waited for a planning slot.
        """
        if self.knowledge.log_error:
            return False
        t0 = time.monotonic()
        since = self.knowledge.dirty_since or t0   # the triggering observation
        slots = self.slots
        if slots is not None:
            if not slots.acquire(lambda: self.pump(SLOT_POLL_S), self.stopped):
                return False
            self.knowledge.dirty = False   # what was learned while waiting is planned now
        t_plan = time.monotonic()   # the origin leads the vehicle by plan + upload only
        try:
            origin, flown_at, head = self._origin()
            req = self.planner.request(origin, self.spec.goal, self.trip_l_min, flown_at)
            choice = self.planner.plan(self.knowledge.belief.danger(), [req])[0]
        finally:
            if slots is not None:
                slots.release()
        self.last_choice = choice
        path = choice.chosen.path
        t1 = time.monotonic()
        changed = self.tracker.replace(head, path) or first
        if not first and origin == self.spec.goal:
            changed = False   # arriving: the ending (land, loiter, RTL) is already flying
        self.knowledge.record_plan()
        uploaded = False
        ok = True
        if changed:
            ok = self._upload(path, include_takeoff=first)
            uploaded = ok
        t2 = time.monotonic()
        rec = ReplanRecord(trigger, t0, (t1 - t0) * 1e3, (t2 - t1) * 1e3,
                           (t2 - since) * 1e3, choice.chosen.w, choice.budget, uploaded)
        if uploaded and not first:
            self._latencies.append(t2 - t_plan)
        if not first:
            self.report.replans.append(rec)
            self.report.flight.replans += 1
        self.log.info("replan (%s): %.1f ms plan, %.1f ms upload, %.1f ms since the "
                      "observation, w=%.2f, budget left %s, %s",
                      trigger, rec.plan_ms, rec.upload_ms, rec.latency_ms, rec.w,
                      "-" if choice.budget is None else f"{choice.budget:.2f}",
                      "uploaded" if uploaded else ("unchanged" if ok else "UPLOAD FAILED"))
        return ok

    def first_mission(self) -> bool:
        """Plan and upload the mission to take off with, verified where the autopilot
        asks for it. True once the vehicle holds it."""
        return self.replan("initial", first=True) and self.read_back()

    def adopt_flying(self) -> None:
        """A restart in flight: read back the mission the vehicle flies."""
        try:
            self.mission_items = self.vehicle.client.download()
            self.log.info("resumed: vehicle flies a mission of %d items",
                          len(self.mission_items))
        except MissionError as exc:
            self.log.warning("could not read back the mission: %s", exc)
            return
        adapter = self.flight.adapter
        path = mission_path(self.scenario, self.mission_items,
                            adapter.flavour if adapter is not None else "px4")
        if path is None:
            self.log.warning("the mission read back is not one of ours: planning from "
                             "the state log's plan")
            return
        self.tracker.adopt_mission(path)

    def _upload(self, path: list[Cell], include_takeoff: bool) -> bool:
        adapter = self.flight.adapter
        assert adapter is not None
        build = build_mission(self.scenario, self.spec.id, path,
                              autopilot=adapter.flavour, include_takeoff=include_takeoff)
        items = build.items
        if not include_takeoff and adapter.marks_current:
            # the vehicle switches to the new mission as soon as it is complete: name the
            # item to fly to in the upload itself (then confirmed by set current)
            k = waypoint_ahead(path, build.waypoint_cells, self._position_now())
            seq = build.first_waypoint_seq + k
            items = [replace(it, current=int(it.seq == seq)) for it in items]
        attempt = 0
        end = time.monotonic() + self.ready_timeout
        while attempt < UPLOAD_ATTEMPTS and not self.stopped():
            try:
                self.vehicle.client.upload(items)
                self.mission = build
                if not include_takeoff:
                    k = waypoint_ahead(path, build.waypoint_cells, self._position_now())
                    adapter.set_current(self.vehicle, build.first_waypoint_seq + k)
                self.mission_items = build.items
                self.mission_count += 1
                self.report.uploads += 1
                self._save_mission(build.items)
                return True
            except MissionError as exc:
                if adapter.retry_upload_later(exc) and time.monotonic() < end:
                    self.log.info("mission storage not ready (%s); retrying", exc)
                    retry = time.monotonic() + STORAGE_RETRY_S
                    while time.monotonic() < retry and not self.stopped():
                        self.pump(0.05)
                    continue
                attempt += 1
                self.report.upload_failures += 1
                self.log.warning("upload attempt %d failed: %s", attempt, exc)
        return False

    def _save_mission(self, items: list[MissionItem]) -> None:
        if self.missions_dir is None:
            return
        self.missions_dir.mkdir(parents=True, exist_ok=True)
        path = self.missions_dir / f"uav{self.spec.id}_{self.mission_count:03d}.plan"
        write_plan(path, make_plan(items, home_of(self.scenario, self.spec.id)))

    def read_back(self) -> bool:
        """Before flying, where the autopilot asks for it (a failed ArduPilot upload can
        leave a partly overwritten mission): the vehicle holds the mission's stored form."""
        adapter = self.flight.adapter
        assert adapter is not None
        if not adapter.verify_before_flight:
            return True
        try:
            got = self.vehicle.client.download()
        except MissionError as exc:
            self.log.warning("read-back of the first mission failed: %s", exc)
            return False
        diffs = compare_plans(self.mission_items, got, skip_home=True,
                              autopilot=adapter.flavour)
        if diffs:
            self.log.warning("the vehicle holds another mission than the one uploaded: %s",
                             "; ".join(diffs[:3]))
        return not diffs

    def goal_item_reached(self, seq: int) -> bool:
        """MISSION_ITEM_REACHED seq is the mission's last waypoint, at the goal."""
        m = self.mission
        return (m is not None and bool(m.waypoint_cells)
                and seq == m.first_waypoint_seq + len(m.waypoint_cells) - 1
                and m.waypoint_cells[-1] == self.spec.goal)


__all__ = ["Replanner"]
