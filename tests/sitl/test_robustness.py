"""Hostile input at a vehicle: nothing crashes, everything is counted, it keeps answering."""

from __future__ import annotations

import math
import random
import struct

import pytest

from mavlink_bridge.dialect import mavlink as M
from mavlink_bridge.observations import PAYLOAD_TYPE_OBSERVATION, Observation, encode_observation
from mission_planner.scenario import Scenario
from sitl.commands import COMMANDS
from sitl.fleet import Fleet
from sitl.vehicle import Vehicle
from tests.sitl.helpers import Gcs

pytestmark = pytest.mark.timeout(60)


def _hb(gcs: Gcs) -> bytes:
    return bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs.mav))


def _tunnel(gcs: Gcs, payload: bytes, length: int | None = None) -> bytes:
    data = list(payload[:128]) + [0] * (128 - len(payload[:128]))
    n = len(payload) if length is None else length
    return bytes(M.MAVLink_tunnel_message(1, 1, PAYLOAD_TYPE_OBSERVATION, n, data).pack(gcs.mav))


def test_garbage_truncated_bad_crc_and_unknown_ids_are_counted(inproc_fleet: Fleet,
                                                               gcs: Gcs) -> None:
    rng = random.Random(5)
    good = _hb(gcs)
    bad_crc = good[:-1] + bytes(((good[-1] + 1) & 0xFF,))
    unknown = bytes((0xFD, 4, 0, 0, 0, 245, 190)) + struct.pack("<I", 9999)[:3] + b"\1\2\3\4\0\0"
    for _ in range(50):
        gcs.send_raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
    gcs.send_raw(good[:-3])           # truncated
    gcs.send_raw(good[:5])            # a header fragment
    gcs.send_raw(bad_crc)
    gcs.send_raw(unknown)
    gcs.send_raw(b"\xfe\x09" + good[2:])  # MAVLink 1 magic on a v2 frame
    gcs.send_raw(b"")
    ack = gcs.command(1, 31999)  # still alive and answering
    assert ack is not None and ack.result == 3
    st = inproc_fleet.vehicles[0].stats
    assert st.rx_bad >= 3 and st.handler_errors == 0 and st.rx_parser_resets == 0


def test_hostile_tunnel_payloads_are_counted(inproc_fleet: Fleet, gcs: Gcs) -> None:
    ok = encode_observation(Observation(9, 1, 5, (((1, 1), True),)))
    out_of_grid = encode_observation(Observation(9, 2, 5, (((999, 999), True), ((3, 3), False))))
    hostile = [
        _tunnel(gcs, b"", 0),
        _tunnel(gcs, ok, 255),            # length beyond the 128-byte array
        _tunnel(gcs, ok[:-1]),            # truncated payload
        _tunnel(gcs, b"\x07" + ok[1:]),   # unknown version
        _tunnel(gcs, bytes(random.Random(1).randrange(256) for _ in range(128))),
        _tunnel(gcs, out_of_grid),
        _tunnel(gcs, ok),
        _tunnel(gcs, ok),                 # duplicate
    ]
    for data in hostile:
        gcs.send_raw(data)
    assert gcs.command(1, 31999) is not None
    v = inproc_fleet.vehicles[0]
    assert v.stats.tunnel_rx == len(hostile)
    assert v.stats.tunnel_malformed >= 4
    assert v.obs_rx.stats.out_of_grid_cells == 1 and v.obs_rx.stats.duplicates == 1
    assert v.stats.handler_errors == 0


def test_commands_with_nan_inf_and_huge_params_never_raise(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1)
    rng = random.Random(2)
    mav = M.MAVLink(None, 245, 190)
    values = [math.nan, math.inf, -math.inf, 1e30, -1e30, 0.0, -1.0, 3.0e9, 148.0, 33.0]
    for cmd in list(COMMANDS) + [1, 65535]:
        for _ in range(20):
            p = [rng.choice(values) for _ in range(7)]
            v.receive(M.MAVLink_command_long_message(1, 1, cmd, 0, *p).pack(mav), 0.0)
            v.receive(M.MAVLink_command_int_message(
                1, 1, 0, cmd, 0, 0, *p[:4], rng.randrange(-2**31, 2**31),
                rng.randrange(-2**31, 2**31), p[6]).pack(mav), 0.0)
        v.step(v.t, 0.02, 0.0)
    assert v.stats.handler_errors == 0
    acks = [m for d in v.take_datagrams() for m in M.MAVLink(None).parse_buffer(d) or []
            if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == v.stats.commands  # every command answered


def test_mission_messages_with_hostile_fields_never_raise(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1)
    mav = M.MAVLink(None, 245, 190)
    msgs = [
        M.MAVLink_mission_count_message(1, 1, 65535, 0, 0),
        M.MAVLink_mission_count_message(1, 1, 3, 77, 0),
        M.MAVLink_mission_request_list_message(1, 1, 200),
        M.MAVLink_mission_clear_all_message(1, 1, 9),
        M.MAVLink_mission_count_message(1, 1, 2, 0, 0),
        M.MAVLink_mission_item_message(1, 1, 0, 3, 16, 0, 1, math.nan, math.inf, 0, 0,
                                       math.nan, math.inf, 1e38, 0),
        M.MAVLink_mission_item_int_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, 2**31 - 1,
                                           -2**31, math.nan, 0),
        M.MAVLink_mission_request_int_message(1, 1, 60000, 0),
        M.MAVLink_mission_set_current_message(1, 1, 65535),
        M.MAVLink_mission_ack_message(1, 1, 200, 0, 0),
        M.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", math.nan, 9),
        M.MAVLink_param_set_message(1, 1, b"GF_ACTION", math.inf, 6),
        M.MAVLink_param_set_message(1, 1, b"\xff\xfe\x00garbage", 1.0, 77),
        M.MAVLink_param_request_read_message(1, 1, b"", 32767),
        M.MAVLink_param_request_read_message(1, 1, b"\xc3\x28", -1),
    ]
    for m in msgs:
        v.receive(m.pack(mav), 0.0)
        v.step(v.t, 0.02, 1.0)
    assert v.stats.handler_errors == 0
    # whatever was accepted flies without raising
    v.nav.arm(True)
    v.nav.set_mode(4, 4)
    for _ in range(200):
        v.step(v.t, 0.02, 2.0)
        v.streams.emit_due(*v.latlon_fast())
    assert v.take_datagrams()
