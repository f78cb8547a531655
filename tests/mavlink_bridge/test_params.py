"""The parameter protocol of one component (mavlink_bridge.params), without a link."""

from __future__ import annotations

import math
import struct

import pytest

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.params import (
    INT32,
    REAL32,
    ParamServer,
    ParamSpec,
    decode_value,
    encode_value,
)

SPECS = [ParamSpec("GAIN", REAL32, 0.5, 0.0, 1.0, special=(-1.0,)),
         ParamSpec("MODE", INT32, 1, 0, 2, values=(0, 2, 1))]


def _mav():
    return mavlink.MAVLink(None, srcSystem=245, srcComponent=190)


def _set(name: str, value: float, ptype: int = REAL32):
    return _mav().param_set_encode(3, 191, name.encode(), value, ptype)


def _bytewise(i: int) -> float:
    return struct.unpack("<f", struct.pack("<i", i))[0]


def test_request_list_sends_every_parameter_with_count_and_index():
    srv = ParamServer(SPECS)
    reply = srv.handle(_mav().param_request_list_encode(3, 191))
    assert [(v.param_id, v.param_count, v.param_index) for v in reply.values] == [
        ("GAIN", 2, 0), ("MODE", 2, 1)]


def test_request_read_by_name_and_by_index():
    srv = ParamServer(SPECS)
    by_name = srv.handle(_mav().param_request_read_encode(3, 191, b"MODE", -1))
    by_index = srv.handle(_mav().param_request_read_encode(3, 191, b"ignored", 0))
    assert [v.param_id for v in by_name.values] == ["MODE"]
    assert [v.param_id for v in by_index.values] == ["GAIN"]


def test_request_read_of_unknown_name_or_index_is_not_answered():
    srv = ParamServer(SPECS)
    assert srv.handle(_mav().param_request_read_encode(3, 191, b"NOPE", -1)).values == []
    assert srv.handle(_mav().param_request_read_encode(3, 191, b"", 7)).values == []


def test_set_real32_answers_with_the_value_now_in_force():
    srv = ParamServer(SPECS)
    reply = srv.handle(_set("GAIN", 0.2))
    assert srv.get("GAIN") == 0.2   # float32 0.2 read back as the 0.2 that was typed
    assert reply.change is not None and (reply.change.old, reply.change.new) == (0.5, 0.2)
    assert reply.values[0].param_id == "GAIN"
    assert reply.values[0].param_value == pytest.approx(0.2)


@pytest.mark.parametrize("raw", [2.0, _bytewise(2)], ids=["c_cast", "bytewise"])
def test_set_int32_is_read_in_either_encoding(raw):
    srv = ParamServer(SPECS)
    srv.handle(_set("MODE", raw, INT32))
    assert srv.get("MODE") == 2


def test_int32_goes_out_bytewise_for_px4_and_cast_for_ardupilot():
    px4 = ParamServer(SPECS, "bytewise").value_message("MODE")
    apm = ParamServer(SPECS, "c_cast").value_message("MODE")
    assert struct.pack("<f", px4.param_value) == struct.pack("<i", 1)
    assert apm.param_value == 1.0


def test_real32_write_of_a_whole_number_sets_an_int32_as_ardupilot_does():
    srv = ParamServer(SPECS)
    reply = srv.handle(_set("MODE", 2.0, REAL32))
    assert srv.get("MODE") == 2 and reply.change is not None


def test_set_of_the_special_value_outside_the_range_is_accepted():
    srv = ParamServer(SPECS)
    srv.handle(_set("GAIN", -1.0))
    assert srv.get("GAIN") == -1.0


@pytest.mark.parametrize("name,value,ptype", [
    ("GAIN", math.nan, REAL32),
    ("GAIN", 1.5, REAL32),
    ("GAIN", -0.5, REAL32),
    ("GAIN", 0.3, INT32),
    ("MODE", 3.0, INT32),
    ("MODE", 1.5, INT32),
    ("MODE", 1.5, REAL32),
], ids=["nan", "above", "below", "int-type-for-real", "not-in-enum", "not-integer",
        "real-type-not-whole"])
def test_bad_set_changes_nothing_and_sends_the_value_in_force(name, value, ptype):
    srv = ParamServer(SPECS)
    before = srv.values()
    reply = srv.handle(_set(name, value, ptype))
    assert srv.values() == before
    assert reply.change is None and reply.rejected.startswith(name)
    assert [v.param_id for v in reply.values] == [name]
    sent = decode_value(reply.values[0].param_value, reply.values[0].param_type)
    assert sent == before[name]


def test_set_of_unknown_name_changes_nothing_and_says_so_in_text():
    srv = ParamServer(SPECS)
    before = srv.values()
    reply = srv.handle(_set("NOPE", 0.1))
    assert srv.values() == before
    assert reply.values == [] and reply.texts == ["unknown param: NOPE"]


def test_veto_refuses_a_valid_value():
    srv = ParamServer(SPECS, veto=lambda ch: "not now" if ch.new == 0.0 else None)
    reply = srv.handle(_set("GAIN", 0.0))
    assert srv.get("GAIN") == 0.5 and reply.rejected == "GAIN: not now"


def test_setting_the_value_in_force_is_no_change():
    srv = ParamServer(SPECS)
    reply = srv.handle(_set("GAIN", 0.5))
    assert reply.change is None and len(reply.values) == 1


def test_encode_decode_round_trip_int32_both_encodings():
    for enc in ("bytewise", "c_cast"):
        assert decode_value(encode_value(7, INT32, enc), INT32) == 7


def test_spec_rejects_a_default_it_does_not_accept():
    with pytest.raises(ValueError, match="default"):
        ParamSpec("X", REAL32, 2.0, 0.0, 1.0)
