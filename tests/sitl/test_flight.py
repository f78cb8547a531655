"""Flying missions: timing of the ideal model, quad and plane, sensing, fence, lethal mode."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import pytest

from mavlink_bridge.dialect import mavlink as M
from mavlink_bridge.observations import ObservationReceiver
from mission_planner.geofence import build_fence
from mission_planner.habitat import sense_block, truth_occupancy
from mission_planner.mission_builder import build_mission
from mission_planner.scenario import Cell, Scenario
from sitl.fleet import Fleet, FleetOptions
from sitl.navigator import SUB_LOITER
from tests.sitl.helpers import Gcs

pytestmark = pytest.mark.timeout(90)

PATH: list[Cell] = [(0, 2), (1, 2), (2, 3), (3, 3), (4, 4), (5, 4), (6, 4), (7, 3)]


def _fleet(sc: Scenario, **kw: object) -> Fleet:
    n = len(sc.fleet.uavs)
    opts = FleetOptions(**{"speedup": 1000.0, "local_ports": (0,) * n,  # type: ignore[arg-type]
                           "remote_ports": (9,) * n, "telemetry": False, **kw})
    return Fleet(sc, opts)


def _fly(sc: Scenario, path: Sequence[Cell], max_sim_s: float = 600.0, **kw: object) -> Fleet:
    """Vehicle 1 flies `path` (loaded in-process), the fleet runs until it is done."""
    f = _fleet(sc, **kw)
    v = f.vehicles[0]
    v.load_plan(build_mission(sc, 1, list(path)).items)
    assert v.arm_and_start()
    try:
        f.run(until=lambda fl: (fl.vehicles[0].nav.complete and not fl.vehicles[0].nav.armed)
              or not fl.vehicles[0].alive, max_sim_s=max_sim_s)
    finally:
        f.close()
    return f


def test_ideal_flight_over_udp_senses_each_cell_with_model_timing(small: Scenario,
                                                                  gcs: Gcs) -> None:
    n = len(small.fleet.uavs)
    f = Fleet(small, FleetOptions(speedup=40.0, local_ports=(0,) * n,
                                  remote_ports=(gcs.port,) + (9,) * (n - 1),
                                  telemetry_cap_hz=1.0))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    items = build_mission(small, 1, PATH).items
    with f:
        assert gcs.upload(1, items).type == 0
        assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == 0
        assert gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == 0
        assert gcs.wait("MISSION_CURRENT", timeout=30,
                        pred=lambda m: m.mission_state == 5) is not None
    rx = ObservationReceiver(grid_size=(small.grid.nx, small.grid.ny))
    obs = rx.feed(m for m in gcs.log if m.get_type() == "TUNNEL")
    assert rx.stats.malformed == 0
    truth = truth_occupancy(small.grid, small.threat)
    centres = []
    for o in obs:
        assert o.observer == 1
        block = dict(o.cells)
        centre = next(c for c in PATH if set(dict(sense_block(c, truth))) == set(block))
        assert sorted(o.cells) == sorted(sense_block(centre, truth))
        centres.append(centre)
    assert centres == PATH  # start cell at take-off ... goal, each once
    speed, size = small.fleet.uavs[0].speed_mps, small.grid.cell_size_m
    for a, b, oa, ob in zip(PATH, PATH[1:], obs, obs[1:], strict=False):
        d = math.hypot(b[0] - a[0], b[1] - a[1])
        assert ob.time_ms - oa.time_ms == pytest.approx(d * size / speed * 1000, abs=2)
    assert [o.seq for o in obs] == list(range(len(obs)))


@pytest.mark.parametrize("model", ["quad", "plane"])
def test_quad_and_plane_fly_the_mission_to_the_goal(small: Scenario, model: str) -> None:
    f = _fly(small, PATH, model=model)
    v = f.vehicles[0]
    assert v.nav.complete and not v.nav.armed and v.nav.st.on_ground
    s = small.grid.cell_size_m
    gx, gy = (PATH[-1][0] + 0.5) * s, (PATH[-1][1] + 0.5) * s
    limit = 5.0 if model == "quad" else 3 * 60.0  # a plane lands off its circle
    assert math.hypot(v.nav.st.x - gx, v.nav.st.y - gy) < limit
    ideal = _fly(small, PATH)
    assert f.t > ideal.t  # acceleration, climbs, turns and landing take time
    sensed = v.stats.sensed_cells
    assert sensed[0] == PATH[0] and sensed[-1] == PATH[-1]  # start and goal at least
    if model == "quad":  # a plane with a 60 m turn radius strays over 40 m cells
        assert [c for c in PATH if c in sensed] == sensed  # in order, nothing off the path


def test_plane_turn_radius_is_respected(small: Scenario) -> None:
    f = _fleet(small, model="plane")
    v = f.vehicles[0]
    v.load_plan(build_mission(small, 1, PATH).items)
    v.arm_and_start()
    p = v.nav.model.p
    worst = 0.0
    for k in range(20000):
        v.step(k * 0.02, 0.02, 0.0)
        if not v.nav.st.on_ground:
            speed = math.hypot(v.nav.st.vx, v.nav.st.vy)
            worst = max(worst, abs(v.nav.st.yaw_rate) * p.turn_radius / max(speed, 1e-9))
        if v.nav.complete:
            break
    f.close()
    assert v.nav.complete
    assert worst <= 1.0 + 1e-6  # yaw rate never exceeds v / R


@pytest.mark.parametrize("ending", ["rtl", "loiter"])
def test_endings(small: Scenario, ending: str) -> None:
    sc = dataclasses.replace(small, fleet=dataclasses.replace(small.fleet, ending=ending))
    f = _fly(sc, PATH, max_sim_s=200.0)
    v = f.vehicles[0]
    s = sc.grid.cell_size_m
    if ending == "rtl":
        assert v.nav.complete and v.nav.st.on_ground
        assert math.hypot(v.nav.st.x - v.home_xy[0], v.nav.st.y - v.home_xy[1]) < 1e-6
    else:  # NAV_LOITER_UNLIM never completes (PX4): it stays over the goal
        assert not v.nav.complete and v.nav.armed and v.nav.goal_reached
        assert v.nav.current == len(v.nav.items) - 1
        goal = ((PATH[-1][0] + 0.5) * s, (PATH[-1][1] + 0.5) * s)
        assert math.hypot(v.nav.st.x - goal[0], v.nav.st.y - goal[1]) < 0.05  # degE7 rounding


@pytest.mark.parametrize(("action", "mode"), [("hold", SUB_LOITER), ("rtl", 5), ("land", 6)])
def test_fence_breach_triggers_configured_action(small: Scenario, action: str,
                                                 mode: int) -> None:
    sc = dataclasses.replace(small, geofence=dataclasses.replace(small.geofence, action=action))
    fence = build_fence(sc, [(4, 4)])  # an exclusion zone on the path
    f = _fleet(sc)
    v = f.vehicles[0]
    v.load_plan(build_mission(sc, 1, PATH).items)
    v.load_plan(fence, mission_type=1)
    v.arm_and_start()
    f.run(until=lambda fl: fl.vehicles[0].nav.breaches > 0, max_sim_s=120.0)
    f.run(max_sim_s=60.0)
    f.close()
    assert v.nav.breaches == 1
    assert v.nav.sub == mode and not v.nav.goal_reached
    if action == "rtl":
        assert v.nav.st.on_ground
        assert math.hypot(v.nav.st.x - v.home_xy[0], v.nav.st.y - v.home_xy[1]) < 1e-6


def test_fence_action_none_lets_it_through(small: Scenario) -> None:
    sc = dataclasses.replace(small, geofence=dataclasses.replace(small.geofence, action="none"))
    f = _fleet(sc)
    v = f.vehicles[0]
    v.load_plan(build_mission(sc, 1, PATH).items)
    v.load_plan(build_fence(sc, [(4, 4)]), mission_type=1)
    v.arm_and_start()
    f.run(until=lambda fl: fl.vehicles[0].nav.complete, max_sim_s=200.0)
    f.close()
    assert v.nav.complete and v.nav.breaches == 0


def _deadly(small: Scenario) -> Scenario:
    agents = ((5, 4), (6, 5))
    threat = dataclasses.replace(small.threat, agents=agents, agent_strengths=(1.0, 1.0),
                                 n_hostile=2)
    return dataclasses.replace(small, threat=threat)


def test_lethal_mode_shoots_down_deterministically_and_silences(small: Scenario) -> None:
    sc = _deadly(small)
    runs = [_fly(sc, PATH, lethal=True, seed=s) for s in (4, 4)]
    a, b = (r.vehicles[0] for r in runs)
    assert not a.alive and a.shot_at in PATH[1:]
    assert (a.shot_at, a.stats.sensed_cells) == (b.shot_at, b.stats.sensed_cells)
    assert [o.cells for o in a.sensing.observations] == [o.cells for o in b.sensing.observations]
    assert a.stats.sensed_cells[-1] == a.shot_at  # its last report is the fatal cell
    a.send_msg(a.ap.mission_current())
    assert a.take_datagrams() == []  # a shot vehicle transmits nothing
    safe = _fly(sc, PATH, lethal=False, seed=4).vehicles[0]
    assert safe.alive and safe.nav.complete


def test_sensor_noise_is_seeded(small: Scenario) -> None:
    sc = dataclasses.replace(small, sensor=dataclasses.replace(small.sensor,
                                                               false_positive=1.0))
    v = _fly(sc, PATH[:3]).vehicles[0]
    assert all(occ for o in v.sensing.observations for _, occ in o.cells)
    sc = dataclasses.replace(small, sensor=dataclasses.replace(small.sensor,
                                                               false_positive=0.3,
                                                               false_negative=0.3))
    a = _fly(sc, PATH, seed=1).vehicles[0]
    b = _fly(sc, PATH, seed=1).vehicles[0]
    c = _fly(sc, PATH, seed=2).vehicles[0]
    assert [o.cells for o in a.sensing.observations] == [o.cells for o in b.sensing.observations]
    assert [o.cells for o in a.sensing.observations] != [o.cells for o in c.sensing.observations]


def _cmd(v: Any, command: int, *params: float) -> int:
    from mavlink_bridge.dialect import mavlink as M
    from tests.sitl.helpers import parse

    p = list(params) + [0.0] * (7 - len(params))
    v.receive(M.MAVLink_command_long_message(1, 1, command, 0, *p).pack(M.MAVLink(None, 245,
                                                                               190)), 0.0)
    acks = [m for d in v.take_datagrams() for m in parse(d) if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == command
    return int(acks[0].result)


def _run(v: Any, seconds: float) -> None:
    for _ in range(int(seconds / 0.02)):
        v.step(v.t, 0.02, 0.0)


def test_commanded_takeoff_hold_reposition_rtl_and_land(small: Scenario) -> None:
    from sitl.vehicle import Vehicle

    v = Vehicle(small, small.fleet.uavs[0], 1, None)
    assert _cmd(v, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == 0
    assert _cmd(v, M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 15.0) == 0  # take off to 15 m
    _run(v, 1.0)
    assert v.nav.st.alt == pytest.approx(15.0) and v.nav.sub == SUB_LOITER
    lat, lon = v.georef.cell_center((3, 2))
    assert _cmd(v, M.MAV_CMD_DO_REPOSITION, -1.0, 0.0, 0.0, math.nan, lat, lon, 20.0) == 0
    _run(v, 20.0)
    s = small.grid.cell_size_m
    # COMMAND_LONG carries lat/lon as float32 (~0.5 m here); COMMAND_INT would be exact
    assert math.hypot(v.nav.st.x - 3.5 * s, v.nav.st.y - 2.5 * s) < 1.0
    assert v.nav.st.alt == pytest.approx(20.0)
    assert _cmd(v, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0  # RTL: home and land
    _run(v, 20.0)
    assert v.nav.st.on_ground and math.hypot(v.nav.st.x - v.home_xy[0],
                                             v.nav.st.y - v.home_xy[1]) < 1e-6
    _run(v, 3.0)
    assert not v.nav.armed  # auto-disarm after landing
    assert _cmd(v, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == 0 and _cmd(v, M.MAV_CMD_NAV_TAKEOFF) == 0
    _run(v, 1.0)
    assert _cmd(v, M.MAV_CMD_NAV_LAND) == 0  # LAND where it is
    _run(v, 1.0)
    assert v.nav.st.on_ground


def test_pause_and_continue_a_mission(small: Scenario) -> None:
    from sitl.vehicle import Vehicle

    v = Vehicle(small, small.fleet.uavs[0], 1, None)
    v.load_plan(build_mission(small, 1, PATH).items)
    assert v.arm_and_start()
    _run(v, 5.0)
    assert _cmd(v, M.MAV_CMD_DO_PAUSE_CONTINUE, 0.0) == 0  # pause: hold where it is
    x, y = v.nav.st.x, v.nav.st.y
    _run(v, 5.0)
    assert (v.nav.st.x, v.nav.st.y) == (x, y) and v.nav.mission_state() == 4  # PAUSED
    assert _cmd(v, M.MAV_CMD_DO_PAUSE_CONTINUE, 1.0) == 0
    _run(v, 60.0)
    assert v.nav.complete


@pytest.mark.parametrize("max_sim_s,ticks", [(0.01, 1), (0.02, 1), (0.05, 3), (1.0, 50)])
def test_a_sim_time_limit_ends_the_run_at_the_first_step_reaching_it(
        small: Scenario, max_sim_s: float, ticks: int) -> None:
    # nothing armed, a limit shorter than one physics step (dt 0.02) included
    f = _fleet(small)
    try:
        f.run(max_sim_s=max_sim_s)
    finally:
        f.close()
    assert f.stats.ticks == ticks and f.t == pytest.approx(ticks * 0.02)
