"""Sensor sources of an agent, fed messages directly (no sockets)."""

from __future__ import annotations

from typing import Any

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.observations import PAYLOAD_TYPE_OBSERVATION, Observation, encode_observation
from mavplan.daemon.sensors import AutoSensor, EmulatedSensor, VehicleSensor, make_sensor
from mission_planner.geodesy import georef_for
from mission_planner.habitat import sense_block, truth_occupancy
from mission_planner.metrics import block_centre
from mission_planner.scenario import load_scenario

SC = load_scenario("small")
GEO = georef_for(SC.grid)
SPEED = 12.0   # m/s along +u (east on a grid with heading 0)


def _position(t: float, u: float, v: float) -> Any:
    lat, lon = GEO.grid_to_latlon(u, v)
    msg = mavlink.MAVLink_global_position_int_message(
        round(t * 1000), round(float(lat) * 1e7), round(float(lon) * 1e7), 40000, 40000,
        0, round(SPEED * 100), 0, 0)
    return msg


def _fly_row(sensor: Any, row: int, cells: int, t0: float = 0.0) -> list[Observation]:
    """Fly along row `row` through the centres of cells 0..cells-1 (and on, past the last
    one) at 10 Hz samples."""
    out: list[Observation] = []
    step = SPEED / SC.grid.cell_size_m * 0.1
    u, t = 0.5, t0
    while u <= cells:
        out += sensor.on_message(_position(t, u, row + 0.5), True)
        u += step
        t += 0.1
    return out


def test_emulated_sensor_reports_each_centre_from_the_truth() -> None:
    sensor = EmulatedSensor(SC, agent_id=2, seed=0)
    obs = _fly_row(sensor, row=6, cells=6)
    truth = truth_occupancy(SC.grid, SC.threat)
    assert [o.seq for o in obs] == list(range(6))
    assert all(o.observer == 2 for o in obs)
    assert [sorted(o.cells) for o in obs] == [sorted(sense_block((x, 6), truth))
                                              for x in range(6)]


def test_emulated_sensor_is_silent_on_the_ground() -> None:
    sensor = EmulatedSensor(SC, agent_id=1, seed=0)
    assert sensor.on_message(_position(0.0, 0.5, 2.5), False) == []


def test_emulated_sensor_reports_a_pass_a_lockstep_step_completes() -> None:
    """Held at a centre (time stopped), the pass is reported from the step, not from a
    position that will come only after the acknowledgement; once only."""
    sensor = EmulatedSensor(SC, agent_id=1, seed=0)
    step = SPEED / SC.grid.cell_size_m * 0.1
    # approaching the centre of (2, 6): samples until 0.02 cells short of it, none past it
    u, t = 1.6, 0.0
    before: list[Observation] = []
    while u < 2.48:
        before += sensor.on_message(_position(t, u, 6.5), True)
        u += step
        t += 0.1
    assert [block_centre([c for c, _ in o.cells], SC.grid) for o in before] == [(1, 6)]
    held = sensor.at_centre((2, 6), 3.0)
    assert [(block_centre([c for c, _ in o.cells], SC.grid), o.seq) for o in held] == [
        ((2, 6), 1)]
    assert sensor.at_centre((2, 6), 3.0) == []
    assert sensor.on_message(_position(t, 2.52, 6.5), True) == []


def test_vehicle_sensor_ignores_lockstep_centres() -> None:
    assert VehicleSensor(1, (SC.grid.nx, SC.grid.ny)).at_centre((2, 6), 1.0) == []


def _tunnel_report(sysid: int, seq: int) -> Any:
    obs = Observation(sysid, seq, 1000, (((0, 2), False), ((1, 2), False)))
    payload = encode_observation(obs)
    msg = mavlink.MAVLink_tunnel_message(0, 0, PAYLOAD_TYPE_OBSERVATION, len(payload),
                                         list(payload) + [0] * (128 - len(payload)))
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)
    return msg


def test_vehicle_reports_become_the_agents_observations() -> None:
    sensor = VehicleSensor(agent_id=1, grid_size=(SC.grid.nx, SC.grid.ny))
    (obs,) = sensor.on_message(_tunnel_report(sysid=9, seq=4), True)
    assert (obs.observer, obs.seq) == (1, 4)     # the vehicle's own id need not be 1


def test_auto_uses_the_vehicle_once_it_reports() -> None:
    auto = make_sensor("auto", SC, agent_id=1, seed=0)
    assert isinstance(auto, AutoSensor)
    auto.on_message(_position(0.0, 0.5, 2.5), True)
    assert auto.on_message(_tunnel_report(sysid=1, seq=0), True)
    assert auto.chosen is auto.vehicle
    assert _fly_row(auto, row=2, cells=4) == []   # positions are not sensed twice


def test_auto_emulates_without_reports_and_replays_the_start() -> None:
    auto = make_sensor("auto", SC, agent_id=3, seed=0)
    assert isinstance(auto, AutoSensor)
    obs = _fly_row(auto, row=10, cells=8)
    assert auto.chosen is auto.emulated
    assert [o.seq for o in obs] == list(range(8))
    assert [block_centre([c for c, _ in o.cells], SC.grid) for o in obs] == [
        (x, 10) for x in range(8)]                  # from the start cell on

