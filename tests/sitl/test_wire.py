"""The fast encoders produce exactly pymavlink's bytes; PX4's CRC32 and the lat/lon fit."""

from __future__ import annotations

import random
import struct
from typing import Any

import numpy as np
import pytest

from mavlink_bridge.dialect import mavlink as M
from mission_planner.mission_items import MissionItem
from sitl.vehicle import Vehicle
from sitl.wire import FrameEncoder, crc32part, plan_crc32
from tests.sitl.helpers import parse


def _reference_crc32part(data: bytes, crc: int) -> int:
    """NuttX crc32part, bit by bit (poly 0xEDB88320, no inversion)."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc


def test_crc32part_matches_nuttx_definition() -> None:
    rng = random.Random(3)
    for _ in range(20):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        init = rng.randrange(1 << 32)
        assert crc32part(data, init) == _reference_crc32part(data, init)


def test_plan_crc_covers_packed_item_fields() -> None:
    it = MissionItem(seq=0, frame=3, command=16, current=1, autocontinue=1, param1=0.0,
                     param2=5.0, param3=0.0, param4=float("nan"), x=473977000, y=85456000,
                     z=40.0)
    raw = struct.pack("<BHB4fiif", 3, 16, 1, 0.0, 5.0, 0.0, float("nan"), 473977000, 85456000,
                      40.0)
    assert len(raw) == 32
    assert plan_crc32([it]) == _reference_crc32part(raw, 0)
    moved = MissionItem(**{**it.__dict__, "seq": 7, "current": 0})
    assert plan_crc32([moved]) == plan_crc32([it])  # seq/current are not part of it
    assert plan_crc32([it, it]) != plan_crc32([it])


@pytest.mark.parametrize("msg", [
    M.MAVLink_heartbeat_message(2, 12, 157, 67371008, 4, 3),
    M.MAVLink_sys_status_message(1, 2, 3, 4, 16200, -1, 0, 0, 0, 0, 0, 0, 100, 0, 0, 0),
    M.MAVLink_extended_sys_state_message(0, 2),
])
def test_frame_encoder_is_byte_identical_to_pymavlink(msg: Any) -> None:
    enc = FrameEncoder(7, 1)
    enc.seq = 200
    mav = M.MAVLink(None, 7, 1)
    mav.seq = 200
    vals = [getattr(msg, f) for f in msg.ordered_fieldnames]
    assert enc.pack_values(type(msg), *vals) == msg.pack(mav)
    mav.seq = 201
    assert enc.pack_msg(msg) == msg.pack(mav)  # the slow path shares the sequence number
    assert enc.seq == 202


@pytest.mark.parametrize(("yaw", "yaw_rate", "vx", "alt"), [
    (1.57, 0.0, 15.0, 30.0),     # straight east: full GPI, 16-byte ATTITUDE
    (0.0, 0.0, 0.0, 0.0),        # on the ground: truncated GPI (hdg 0)
    (-2.0, 0.3, -3.0, 12.5),     # turning: full ATTITUDE
    (0.001, 0.0, 100.0, 1e4),    # hdg < 256 cdeg, large values
])
def test_hot_telemetry_frames_decode_and_match_pymavlink(small: Any, yaw: float,
                                                         yaw_rate: float, vx: float,
                                                         alt: float) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 3)
    st = v.nav.st
    st.yaw, st.yaw_rate, st.vx, st.alt, st.roll = yaw, yaw_rate, vx, alt, 0.1
    v.t = 12.34
    v.enc.seq = 254
    frames, n = v.hot.frames(st, True, True, 47.3977, 8.5456, v.t)
    assert n == 2 and v.enc.seq == 0
    v.out.add(frames, n)
    data = v.take_datagrams()[0]
    msgs = parse(data)
    assert [m.get_type() for m in msgs] == ["GLOBAL_POSITION_INT", "ATTITUDE"]
    gpi, att = msgs
    assert gpi.lat == 473977000 and gpi.lon == 85456000 and gpi.time_boot_ms == 12340
    assert gpi.relative_alt == int(alt * 1000)
    assert att.yaw == pytest.approx(yaw, abs=1e-6) and att.yawspeed == pytest.approx(yaw_rate)
    mav = M.MAVLink(None, 3, 1)
    mav.seq = 254
    ref = gpi.pack(mav)
    mav.seq = 255
    ref += att.pack(mav)
    assert data == ref


def test_latlon_fit_is_within_a_centimetre(small: Any) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1)
    rng = np.random.default_rng(0)
    s = small.grid.cell_size_m
    worst = 0.0
    for x, y in rng.uniform(0, [small.grid.nx * s, small.grid.ny * s], size=(200, 2)):
        v.nav.st.x, v.nav.st.y = float(x), float(y)
        la, lo = v.latlon_fast()
        ela, elo = v.georef.grid_to_latlon(x / s, y / s)
        worst = max(worst, abs(la - float(ela)), abs(lo - float(elo)))
    assert worst < 1e-7  # degrees: about 1 cm
