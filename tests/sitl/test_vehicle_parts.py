"""The vehicle's parts without sockets: the command table, the telemetry schedule, the
outbox, the lockstep hooks."""

from __future__ import annotations

from typing import Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink as M
from mission_planner.scenario import Scenario
from sitl.commands import COMMANDS, dispatch
from sitl.lockstep import FleetLockstep
from sitl.telemetry import DEFAULT_RATES_HZ
from sitl.vehicle import Vehicle, VehicleOptions, VehicleStats
from sitl.wire import MAX_DATAGRAM, Outbox

GCS = M.MAVLink(None, 245, 190)


def _messages(v: Vehicle) -> list[Any]:
    return [m for d in v.take_datagrams() for m in M.MAVLink(None).parse_buffer(d) or []]


def _command(cmd: int, *params: float, target: int = 1) -> Any:
    p = [*params, *[0.0] * (7 - len(params))]
    msg = M.MAVLink_command_long_message(target, 1, cmd, 0, *p)
    return M.MAVLink(None).parse_buffer(msg.pack(GCS))[0]


def test_the_command_table_is_keyed_by_the_dialects_names() -> None:
    names = {getattr(M, n): n for n in dir(M) if n.startswith("MAV_CMD_")}
    assert {names[c] for c in COMMANDS} >= {"MAV_CMD_SET_MESSAGE_INTERVAL",
                                            "MAV_CMD_REQUEST_MESSAGE", "MAV_CMD_NAV_LAND"}


def test_dispatch_acks_unknown_commands_unsupported_and_skips_others(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1)
    dispatch(v, COMMANDS, _command(31999))
    dispatch(v, COMMANDS, _command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 7.0, target=9))
    (ack,) = [m for m in _messages(v) if m.get_type() == "COMMAND_ACK"]
    assert (ack.command, ack.result) == (31999, M.MAV_RESULT_UNSUPPORTED)
    assert (v.stats.commands, v.stats.commands_unsupported, v.stats.rx_not_for_us) == (1, 1, 1)


def test_set_message_interval_changes_the_schedule(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1)
    sys_status = M.MAVLINK_MSG_ID_SYS_STATUS
    assert v.streams.interval_us(sys_status) == int(1e6 / DEFAULT_RATES_HZ[sys_status])
    dispatch(v, COMMANDS, _command(M.MAV_CMD_SET_MESSAGE_INTERVAL, sys_status, 50_000))
    assert v.streams.interval_us(sys_status) == 50_000
    dispatch(v, COMMANDS, _command(M.MAV_CMD_SET_MESSAGE_INTERVAL, sys_status, -1))
    assert v.streams.interval_us(sys_status) == -1
    assert v.streams.set_interval(M.MAVLINK_MSG_ID_HEARTBEAT, 1e5) == M.MAV_RESULT_UNSUPPORTED
    assert v.streams.set_interval(60000, 1e5) == M.MAV_RESULT_UNSUPPORTED


def test_a_capped_schedule_sends_each_stream_at_most_at_the_cap(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1, VehicleOptions(telemetry_cap_hz=2.0))
    _messages(v)
    for k in range(50):  # one simulated second
        v.t = k * 0.02
        v.streams.emit_due(*v.latlon())
    kinds = [m.get_type() for m in _messages(v)]
    assert kinds.count("GLOBAL_POSITION_INT") == 2 and kinds.count("ATTITUDE") == 2
    assert kinds.count("HEARTBEAT") == 1


def test_outbox_packs_frames_into_datagrams_and_keeps_forced_ones() -> None:
    stats = VehicleStats()
    box = Outbox(stats)
    for _ in range(5):
        box.add(b"x" * 600)
    box.force(b"step")
    assert box.urgent
    out = box.take()
    assert [len(d) for d in out] == [1200, 1200, 600, 4] and max(map(len, out)) <= MAX_DATAGRAM
    assert (stats.tx_messages, stats.tx_datagrams, box.urgent) == (5, 4, False)
    box.add(b"y")
    box.force(b"step")
    assert box.take(silent=True) == [b"step"]


def test_fleet_lockstep_waits_for_every_ack_then_for_nobody(small: Scenario) -> None:
    vs = [Vehicle(small, u, u.id) for u in small.fleet.uavs]
    lockstep = FleetLockstep(vs, resend_s=0.25)
    for i, v in enumerate(vs):
        lockstep.attach(i, v)
    lockstep.issue(now=0.0, t=0.0)
    assert lockstep.step == 0 and lockstep.waiting == set(range(len(vs)))
    steps = [ls.decode(bytes(m.payload)[:m.payload_length]) for v in vs for m in _messages(v)
             if m.get_type() == "TUNNEL" and m.payload_type == ls.PAYLOAD_TYPE_LOCKSTEP]
    assert [s.state for s in steps] == [ls.STATE_GROUND] * len(vs)
    for v in vs:
        assert v.lockstep.on_ack is not None
        v.lockstep.on_ack(0)
    assert lockstep.waiting == set()
    vs[0].lockstep.on_ack(0)  # a duplicate ack changes nothing
    assert lockstep.waiting == set()
