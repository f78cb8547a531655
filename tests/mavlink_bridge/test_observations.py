"""Observation payload codec and receiver (issue 4 item 3, docs/protocol.md)."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.observations import (
    HEADER_SIZE,
    KIND_REPORT,
    KIND_SHARED,
    MAX_CELLS,
    PAYLOAD_TYPE_OBSERVATION,
    TUNNEL_PAYLOAD_MAX,
    Observation,
    ObservationDecodeError,
    ObservationReceiver,
    ObservationSender,
    decode_observation,
    encode_observation,
    split_cells,
)

cells_st = st.dictionaries(
    st.tuples(st.integers(0, 0xFFFF), st.integers(0, 0xFFFF)), st.booleans(),
    min_size=1, max_size=MAX_CELLS,
).map(lambda d: tuple(d.items()))

obs_st = st.builds(
    Observation,
    observer=st.integers(1, 255),
    seq=st.integers(0, 0xFFFFFFFF),
    time_ms=st.integers(0, 0xFFFFFFFF),
    cells=cells_st,
    kind=st.sampled_from([KIND_REPORT, KIND_SHARED]),
)


@given(obs_st)
@settings(max_examples=300, deadline=None)
def test_round_trip(obs: Observation) -> None:
    payload = encode_observation(obs)
    assert len(payload) <= TUNNEL_PAYLOAD_MAX
    assert decode_observation(payload) == obs


@given(st.binary(max_size=140))
@settings(max_examples=500, deadline=None)
def test_random_bytes_decode_or_raise_decode_error(data: bytes) -> None:
    try:
        obs = decode_observation(data)
    except ObservationDecodeError:
        return
    assert encode_observation(obs) == data  # anything accepted is canonical


@given(obs_st, st.data())
@settings(max_examples=200, deadline=None)
def test_truncated_or_extended_payload_rejected(obs: Observation, data: st.DataObject) -> None:
    payload = encode_observation(obs)
    cut = data.draw(st.integers(0, len(payload) - 1))
    with pytest.raises(ObservationDecodeError):
        decode_observation(payload[:cut])
    with pytest.raises(ObservationDecodeError):
        decode_observation(payload + b"\x00")


def test_layout_is_as_documented() -> None:
    obs = Observation(observer=3, seq=0x01020304, time_ms=1000,
                      cells=(((1, 2), True), ((3, 4), False), ((5, 6), True)))
    p = encode_observation(obs)
    assert p[:HEADER_SIZE] == bytes([1, KIND_REPORT, 3, 3]) + struct.pack("<II", 0x01020304, 1000)
    assert p[HEADER_SIZE:HEADER_SIZE + 12] == struct.pack("<HHHHHH", 1, 2, 3, 4, 5, 6)
    assert p[HEADER_SIZE + 12:] == bytes([0b101])
    assert MAX_CELLS == 28


@pytest.mark.parametrize("mutate, why", [
    (lambda p: b"\x02" + p[1:], "version"),
    (lambda p: p[:1] + b"\x09" + p[2:], "kind"),
    (lambda p: p[:2] + b"\x00" + p[3:], "observer 0"),
    (lambda p: p[:3] + b"\x00" + p[4:], "count 0"),
    (lambda p: p[:3] + b"\x1d" + p[4:], "count > max"),
    (lambda p: p[:-1] + bytes([p[-1] | 0x80]), "padding bits"),
    (lambda p: p[:HEADER_SIZE + 4] + p[HEADER_SIZE:HEADER_SIZE + 4] + p[HEADER_SIZE + 8:],
     "duplicate cell"),
])
def test_malformed_payloads_rejected(mutate, why) -> None:
    obs = Observation(observer=3, seq=7, time_ms=5,
                      cells=(((1, 2), True), ((3, 4), False), ((5, 6), True)))
    with pytest.raises(ObservationDecodeError):
        decode_observation(mutate(encode_observation(obs)))


@pytest.mark.parametrize("obs", [
    Observation(1, 0, 0, ()),
    Observation(1, 0, 0, tuple(((i, 0), True) for i in range(MAX_CELLS + 1))),
    Observation(0, 0, 0, (((0, 0), True),)),
    Observation(1, 2**32, 0, (((0, 0), True),)),
    Observation(1, 0, -1, (((0, 0), True),)),
    Observation(1, 0, 0, (((70000, 0), True),)),
    Observation(1, 0, 0, (((1, 1), True), ((1, 1), False))),
])
def test_encode_rejects_what_does_not_fit(obs) -> None:
    with pytest.raises(ValueError):
        encode_observation(obs)


def test_split_numbers_chunks_consecutively() -> None:
    cells = [((i, i), i % 2 == 0) for i in range(60)]
    chunks = split_cells(5, 0xFFFFFFFF, 10, cells)
    assert [len(c.cells) for c in chunks] == [28, 28, 4]
    assert [c.seq for c in chunks] == [0xFFFFFFFF, 0, 1]
    assert [cell for c in chunks for cell in c.cells] == cells


class _Wire:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b


def _tunnels(sender_sysid: int, cells, batches: int = 1):
    wire = _Wire()
    tx = mavlink.MAVLink(wire, srcSystem=sender_sysid, srcComponent=1)
    sender = ObservationSender(tx, observer=sender_sysid)
    for t in range(batches):
        sender.send(100 * t, cells)
    rx = mavlink.MAVLink(None, srcSystem=200, srcComponent=1)
    return rx.parse_buffer(bytes(wire.data)) or []


def test_sender_to_receiver_over_tunnel_messages() -> None:
    cells = [((x, y), (x + y) % 3 == 0) for x in range(8) for y in range(8)]
    msgs = _tunnels(4, cells)
    assert all(m.get_type() == "TUNNEL" and m.payload_type == PAYLOAD_TYPE_OBSERVATION
               for m in msgs)
    rx = ObservationReceiver()
    got = rx.feed(msgs)
    assert [c for o in got for c in o.cells] == cells
    assert rx.stats.accepted == 3


def test_receiver_drops_duplicates_by_observer_and_seq() -> None:
    msgs = _tunnels(4, [((1, 1), True)], batches=3)
    rx = ObservationReceiver()
    got = rx.feed(msgs + msgs[::-1])
    assert [o.seq for o in got] == [0, 1, 2]
    assert rx.stats.duplicates == 3


def test_receiver_counts_hostile_tunnels_and_never_raises() -> None:
    rx = ObservationReceiver()
    wire = _Wire()
    tx = mavlink.MAVLink(wire, srcSystem=9, srcComponent=1)
    tx.tunnel_send(0, 0, PAYLOAD_TYPE_OBSERVATION, 200, [0xFF] * 128)   # length > 128
    tx.tunnel_send(0, 0, PAYLOAD_TYPE_OBSERVATION, 5, [1, 1, 1, 1, 1] + [0] * 123)  # short
    tx.tunnel_send(0, 0, PAYLOAD_TYPE_OBSERVATION, 128, [0xAB] * 128)  # garbage
    tx.tunnel_send(0, 0, 1234, 3, [1, 2, 3] + [0] * 125)  # someone else's payload type
    msgs = mavlink.MAVLink(None, 1, 1).parse_buffer(bytes(wire.data))
    assert rx.feed(msgs) == []
    assert rx.stats.malformed == 3
    assert rx.stats.foreign == 1

    class Weird:
        def get_type(self) -> str:
            return "TUNNEL"

    assert rx.handle_message(Weird()) is None
    assert rx.handle_message(None) is None
    assert rx.stats.malformed == 4


def test_receiver_removes_and_counts_out_of_grid_cells() -> None:
    rx = ObservationReceiver(grid_size=(10, 5))
    cells = (((0, 0), True), ((9, 4), False), ((10, 0), True), ((0, 5), True), ((65535, 1), True))
    got = rx.handle_payload(encode_observation(Observation(2, 0, 0, cells)))
    assert got is not None and got.cells == cells[:2]
    assert rx.stats.out_of_grid_cells == 3
    assert rx.handle_payload(encode_observation(Observation(2, 1, 0, (((50, 50), True),)))) is None
    assert rx.stats.out_of_grid_cells == 4
    assert rx.stats.accepted == 1


def test_receiver_window_bounds_memory_and_rejects_stale() -> None:
    rx = ObservationReceiver(window=10)
    for s in range(100):
        assert rx.handle_payload(encode_observation(Observation(1, s, 0, (((0, 0), True),))))
    assert rx.handle_payload(encode_observation(Observation(1, 50, 0, (((0, 0), True),)))) is None
    assert len(rx._seen[1].recent) <= 21
