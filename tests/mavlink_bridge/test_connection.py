"""Hostile bytes at the bridge: nothing crashes, everything is counted (issue 4)."""

from __future__ import annotations

import socket

import pytest

from mavlink_bridge.connection import MavConnection, open_connection, parse_url
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.link import sim_pair
from mavlink_bridge.observations import (
    PAYLOAD_TYPE_OBSERVATION,
    Observation,
    ObservationReceiver,
    encode_observation,
    tunnel_payload,
)
from mission_planner.errors import InputError
from tests.conftest import free_udp_port


class Buf:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b


def frame(fn, sysid: int = 1) -> bytes:
    """Bytes of one message sent by `fn(mav)`."""
    out = Buf()
    fn(mavlink.MAVLink(out, srcSystem=sysid, srcComponent=1))
    return bytes(out.data)


def heartbeat() -> bytes:
    return frame(lambda m: m.heartbeat_send(2, 12, 1, 0, 3))


@pytest.fixture
def conn():
    _, a, _b = sim_pair()
    return MavConnection(a, 245, 190)


def test_good_frame_decoded(conn) -> None:
    [msg] = conn.feed(heartbeat())
    assert msg.get_type() == "HEARTBEAT" and conn.stats.received == 1


def test_garbage_bytes_counted_and_next_frame_survives(conn) -> None:
    assert conn.feed(b"\x00\x01garbage\xff" * 3) == []
    assert conn.stats.garbage >= 1
    assert [m.get_type() for m in conn.feed(heartbeat())] == ["HEARTBEAT"]


def test_truncated_datagram_counted_and_does_not_eat_next(conn) -> None:
    hb = heartbeat()
    assert conn.feed(hb[:-4]) == []
    assert conn.stats.truncated == 1
    assert [m.get_type() for m in conn.feed(hb)] == ["HEARTBEAT"]


def test_wrong_crc_counted(conn) -> None:
    hb = bytearray(heartbeat())
    hb[-1] ^= 0x55
    assert conn.feed(bytes(hb)) == []
    assert conn.stats.bad_crc == 1


def test_unknown_message_id_counted(conn) -> None:
    hb = bytearray(heartbeat())
    hb[7:10] = (16000001).to_bytes(3, "little")  # an id nobody defines
    assert conn.feed(bytes(hb)) == []
    assert conn.stats.unknown_id == 1


def test_bad_length_and_flags_counted(conn) -> None:
    hb = bytearray(heartbeat())
    hb[2] = 0x80  # unknown incompat flag
    assert conn.feed(bytes(hb)) == []
    assert conn.stats.malformed == 1


def test_random_fuzz_never_raises(conn) -> None:
    import random

    rng = random.Random(1)
    good = heartbeat()
    delivered = 0
    for _ in range(2000):
        n = rng.randrange(0, 80)
        junk = bytes(rng.randrange(256) for _ in range(n))
        if rng.random() < 0.3:
            junk = b"\xfd" + junk  # looks like a frame start
        conn.feed(junk)
        delivered += len(conn.feed(good))
    assert delivered == 2000  # every good datagram after junk still decodes
    assert conn.stats.dropped > 0


def test_hostile_tunnels_through_connection_counted(conn) -> None:
    rx = ObservationReceiver(grid_size=(20, 20))
    conn.add_listener(rx.handle_message)
    ok = encode_observation(Observation(3, 1, 0, (((1, 1), True), ((25, 1), False))))
    conn.feed(frame(lambda m: m.tunnel_send(0, 0, PAYLOAD_TYPE_OBSERVATION, len(ok),
                                            tunnel_payload(ok)), sysid=3))
    conn.feed(frame(lambda m: m.tunnel_send(0, 0, PAYLOAD_TYPE_OBSERVATION, 255,
                                            [0xEE] * 128), sysid=4))
    conn.feed(frame(lambda m: m.tunnel_send(0, 0, PAYLOAD_TYPE_OBSERVATION, 7,
                                            [1] * 7 + [0] * 121), sysid=4))
    assert rx.stats.accepted == 1 and rx.stats.out_of_grid_cells == 1
    assert rx.stats.malformed == 2


def test_listener_exception_does_not_break_receive(conn) -> None:
    def bad(_msg) -> None:
        raise RuntimeError("consumer bug")

    conn.add_listener(bad)
    assert len(conn.feed(heartbeat())) == 1


@pytest.mark.parametrize("url", ["udp:localhost", "serial:/dev/x", "udpin:1.2.3.4:99999",
                                 "tcp::5760", "udpin:127.0.0.1:abc"])
def test_bad_url_is_input_error(url: str) -> None:
    with pytest.raises(InputError, match="--connect"):
        parse_url(url)


def test_parse_url_accepts_usual_forms() -> None:
    assert parse_url("udpin:0.0.0.0:14540") == ("udpin", "0.0.0.0", 14540)
    assert parse_url("udpout:127.0.0.1:14580") == ("udpout", "127.0.0.1", 14580)
    assert parse_url("tcp:localhost:5760") == ("tcp", "localhost", 5760)


def test_udp_loopback_round_trip_with_extension_fields() -> None:
    port = free_udp_port()
    server = open_connection(f"udpin:127.0.0.1:{port}", 1, 1)
    client = open_connection(f"udpout:127.0.0.1:{port}", 245, 190)
    try:
        client.mav.heartbeat_send(6, 8, 0, 0, 4)
        hb = server.recv_match(lambda m: m.get_type() == "HEARTBEAT", 2.0)
        assert hb is not None and hb.get_srcSystem() == 245
        server.mav.mission_ack_send(245, 190, 0, 0, 0xDEADBEEF)  # goes back to the client
        ack = client.recv_match(lambda m: m.get_type() == "MISSION_ACK", 2.0)
        assert ack is not None and ack.opaque_id == 0xDEADBEEF
    finally:
        server.close()
        client.close()


def test_udpin_can_be_preseeded_with_a_peer() -> None:
    port, peer_port = free_udp_port(), free_udp_port()
    peer = open_connection(f"udpin:127.0.0.1:{peer_port}", 245, 190)
    vehicle = open_connection(f"udpin:127.0.0.1:{port}", 1, 1,
                              clients=[("127.0.0.1", peer_port)])
    try:
        vehicle.mav.heartbeat_send(2, 12, 1, 0, 3)
        assert peer.wait_heartbeat(2.0, system_id=1) is not None
    finally:
        vehicle.close()
        peer.close()


def test_tcp_stream_round_trip_split_across_chunks() -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    server = open_connection(f"tcpin:127.0.0.1:{port}", 1, 1)
    client = open_connection(f"tcp:127.0.0.1:{port}", 245, 190)
    try:
        for i in range(20):
            client.mav.mission_count_send(1, 1, i, 0, 0)
        got: list[int] = []
        while len(got) < 20:
            m = server.recv_match(lambda m: m.get_type() == "MISSION_COUNT", 2.0)
            assert m is not None
            got.append(m.count)
        assert got == list(range(20)) and server.stats.truncated == 0
    finally:
        client.close()
        server.close()
