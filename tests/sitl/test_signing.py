"""MAVLink 2 signing on the SITL vehicles (issue 4 item 1, MAVLINK.md section 6).

Real UDP on 127.0.0.1: a signed fleet of one vehicle, a MavConnection client with the same
key (the ground side), and raw packets sent at the vehicle to check what it rejects.
"""

from __future__ import annotations

import dataclasses
import hashlib
import socket
import struct
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from mavlink_bridge.connection import open_connection
from mavlink_bridge.dialect import mavlink as M
from mavlink_bridge.mission_client import MissionClient, compare_plans
from mavlink_bridge.signing import SigningConfig, apply_signing, timestamp_now, write_key
from mission_planner.errors import InputError
from mission_planner.mission_builder import build_mission
from mission_planner.scenario import Scenario
from sitl.cli import build_parser, options_from_args
from sitl.fleet import Fleet, FleetOptions
from sitl.vehicle import Vehicle, VehicleOptions
from sitl.wire import FrameEncoder, FrameSigner, SignatureChecker, SigningParser
from tests.conftest import free_udp_port
from tests.sitl.helpers import Gcs

KEY = hashlib.sha256(b"mavplan sitl signing test").digest()
OTHER = hashlib.sha256(b"not the key").digest()


def _until(cond: Callable[[], bool], timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def _verify(frame: bytes, key: bytes) -> bool:
    return hashlib.sha256(key + frame[:-6]).digest()[:6] == frame[-6:]


def _frames(datagram: bytes) -> list[bytes]:
    """Split a datagram of MAVLink 2 frames (signed or not) by their length fields."""
    out, k = [], 0
    while k < len(datagram):
        assert datagram[k] == 0xFD
        n = 12 + datagram[k + 1] + (13 if datagram[k + 2] & 1 else 0)
        out.append(datagram[k:k + n])
        k += n
    return out


class Signed:
    """A MAVLink 2 sender signing with `key` (pymavlink's own signing code)."""

    def __init__(self, key: bytes | None, sysid: int = 245, compid: int = 190,
                 link_id: int = 0, ts: int | None = None) -> None:
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if key is not None:
            apply_signing(self.mav, SigningConfig(key, link_id=link_id))
            if ts is not None:
                self.mav.signing.timestamp = ts

    def pack(self, msg: Any) -> bytes:
        return bytes(msg.pack(self.mav))


def _mission(sc: Scenario) -> list[Any]:
    x, y = sc.fleet.uavs[0].start
    return build_mission(sc, sc.fleet.uavs[0].id, [(x, y), (x + 1, y), (x + 2, y)]).items


def _set_interval(sysid: int = 1) -> Any:
    """A command the vehicle answers with COMMAND_ACK (GET_MESSAGE_INTERVAL of HEARTBEAT)."""
    return M.MAVLink_command_long_message(sysid, 1, 510, 0, 0, 0, 0, 0, 0, 0, 0)


# --------------------------------------------------------------------------- in process

def test_encoder_signs_frames_that_pymavlink_accepts() -> None:
    enc = FrameEncoder(1, 1, FrameSigner(KEY, link_id=7))
    a = enc.pack_values(M.MAVLink_heartbeat_message, 0, 2, 12, 1, 3, 3)
    b = enc.pack_msg(M.MAVLink_statustext_message(6, b"hello", 0, 0))
    rx = M.MAVLink(None, 0, 0)
    apply_signing(rx, SigningConfig(KEY))
    msgs = rx.parse_buffer(a + b) or []
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "STATUSTEXT"]
    assert all(m._signed and m._link_id == 7 for m in msgs)
    assert a[2] == 0x01 and len(a) == 12 + a[1] + 13
    ts = [int.from_bytes(f[-12:-6], "little") for f in (a, b)]
    assert ts[1] > ts[0] >= timestamp_now() - 100_000


def test_signer_timestamp_strictly_increases_even_when_the_clock_stands_still() -> None:
    s = FrameSigner(KEY)
    s.timestamp = timestamp_now() + 10**9  # far ahead of the wall clock
    got = [s.next_timestamp() for _ in range(5)]
    assert got == list(range(got[0], got[0] + 5))


def test_checker_never_moves_a_stream_on_a_badly_signed_packet() -> None:
    """The pymavlink flaw (MAVLINK.md 6.2): a forged packet with a future timestamp must
    not lock out the genuine sender."""
    chk = SignatureChecker(KEY)
    genuine = Signed(KEY, sysid=9)
    forger = Signed(OTHER, sysid=9, ts=timestamp_now() + 10**9)
    p = SigningParser(chk)
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    assert [m.get_type() for m in p.parse_buffer(genuine.pack(hb)) or []] == ["HEARTBEAT"]
    bad = p.parse_buffer(forger.pack(hb)) or []
    assert [m.get_type() for m in bad] == ["BAD_DATA"]
    assert [m.get_type() for m in p.parse_buffer(genuine.pack(hb)) or []] == ["HEARTBEAT"]
    assert (chk.counts.accepted, chk.counts.bad_signature, chk.counts.replayed) == (2, 1, 0)


def test_new_stream_more_than_a_minute_old_is_replayed(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1, VehicleOptions(signing_key=KEY))
    old = Signed(KEY, ts=timestamp_now() - 6_100_000)
    v.receive(old.pack(_set_interval()), 0.0)
    assert v.stats.signing.replayed == 1 and v.stats.commands == 0


def test_stream_timestamps_survive_a_parser_reset(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1, VehicleOptions(signing_key=KEY))
    pkt = Signed(KEY).pack(_set_interval())
    v.receive(pkt, 0.0)
    v._parser = v._new_parser()  # what receive() does after a parser failure
    v.receive(pkt, 0.0)
    assert v.stats.commands == 1 and v.stats.signing.replayed == 1


def test_no_key_leaves_frames_unsigned_and_accepts_unsigned(small: Scenario) -> None:
    v = Vehicle(small, small.fleet.uavs[0], 1, VehicleOptions())
    v.receive(Signed(None).pack(_set_interval()), 0.0)
    assert v.stats.commands == 1 and v.stats.signing.rejected == 0
    v.streams.heartbeat_now()
    v.streams.emit_due(*v.latlon())
    frames = [f for d in v.take_datagrams() for f in _frames(d)]
    assert len(frames) >= 3 and all(f[2] == 0 for f in frames)


def test_repr_does_not_show_the_key() -> None:
    assert KEY.hex() not in repr(FleetOptions(signing_key=KEY))
    assert "signing_key" not in repr(VehicleOptions(signing_key=KEY))


def test_bad_key_length_rejected() -> None:
    with pytest.raises(ValueError, match="32 bytes"):
        FleetOptions(signing_key=b"short")


# --------------------------------------------------------------------------- over UDP

@pytest.fixture
def signed_fleet(small: Scenario) -> Iterator[tuple[Fleet, int]]:
    """One signed vehicle sending to a free port (the client's), flying nothing yet."""
    client_port = free_udp_port()
    one = dataclasses.replace(small, fleet=dataclasses.replace(small.fleet,
                                                               uavs=small.fleet.uavs[:1]))
    f = Fleet(one, FleetOptions(speedup=5.0, local_ports=(0,), remote_ports=(client_port,),
                                signing_key=KEY, signing_link_id=3))
    f.start()
    yield f, client_port
    f.stop()


def test_client_with_key_uploads_and_downloads_and_heartbeats_verify(
        signed_fleet: tuple[Fleet, int], small: Scenario) -> None:
    fleet, port = signed_fleet
    conn = open_connection(f"udpin:127.0.0.1:{port}", 245, 190, signing=SigningConfig(KEY))
    try:
        hb = conn.wait_heartbeat(5.0, system_id=1)
        assert hb is not None and hb._signed and hb._link_id == 3
        frame = bytes(hb.get_msgbuf())
        assert frame[2] & 1 and _verify(frame, KEY)
        items = _mission(small)
        client = MissionClient(conn, target_system=1)
        client.upload(items)
        assert compare_plans(items, client.download()) == []
        assert conn.stats.rejected_signing == 0 and conn.guard.stats.accepted_signed > 10
        v = fleet.vehicles[0]
        assert v.stats.signing.accepted >= 2 * len(items) and v.stats.signing.rejected == 0
    finally:
        conn.close()


def test_client_without_the_key_rejects_everything_the_vehicle_sends(
        signed_fleet: tuple[Fleet, int]) -> None:
    _, port = signed_fleet
    conn = open_connection(f"udpin:127.0.0.1:{port}", 245, 190, signing=SigningConfig(OTHER))
    try:
        assert conn.wait_heartbeat(1.0, system_id=1) is None
        assert conn.stats.bad_signature > 0
    finally:
        conn.close()


def _acks(gcs: Gcs) -> int:
    return sum(m.get_type() == "COMMAND_ACK" for m in gcs.log)


def test_unsigned_wrongly_signed_and_replayed_rejected_and_counted(
        signed_fleet: tuple[Fleet, int]) -> None:
    fleet, _ = signed_fleet
    v = fleet.vehicles[0]
    addr = ("127.0.0.1", fleet.local_ports[0])
    gcs = Gcs()  # raw socket; its parser has no key, so it sees the signed replies too
    try:
        genuine = Signed(KEY)
        first = genuine.pack(_set_interval())
        gcs.send_raw(first, addr)
        assert _until(lambda: v.stats.commands == 1)
        gcs.send_raw(Signed(None).pack(_set_interval()), addr)          # unsigned
        gcs.send_raw(Signed(OTHER).pack(_set_interval()), addr)         # wrong key
        tampered = bytearray(genuine.pack(_set_interval()))
        tampered[-1] ^= 0xFF                                             # bad signature
        gcs.send_raw(bytes(tampered), addr)
        gcs.send_raw(first, addr)                                        # replayed
        # a forged future timestamp (bad signature) must not block the genuine sender
        gcs.send_raw(Signed(OTHER, ts=timestamp_now() + 10**9).pack(_set_interval()), addr)
        s = v.stats.signing
        assert _until(lambda: (s.unsigned, s.bad_signature, s.replayed) == (1, 3, 1)), s
        assert v.stats.commands == 1 and v.stats.rx_bad == 0
        gcs.send_raw(genuine.pack(_set_interval()), addr)                # next genuine one
        assert _until(lambda: v.stats.commands == 2)
        assert s.accepted == 2 and s.rejected == 5
    finally:
        gcs.close()


def test_replayed_packet_does_not_block_the_next_genuine_one(
        signed_fleet: tuple[Fleet, int]) -> None:
    fleet, _ = signed_fleet
    v = fleet.vehicles[0]
    addr = ("127.0.0.1", fleet.local_ports[0])
    gcs = Gcs()
    try:
        genuine = Signed(KEY)
        a, b = genuine.pack(_set_interval()), genuine.pack(_set_interval())
        gcs.send_raw(b, addr)               # the later one first
        assert _until(lambda: v.stats.commands == 1)
        gcs.send_raw(a, addr)               # older timestamp: replayed
        gcs.send_raw(b, addr)               # the same again: replayed
        assert _until(lambda: v.stats.signing.replayed == 2)
        gcs.send_raw(genuine.pack(_set_interval()), addr)
        assert _until(lambda: v.stats.commands == 2)
    finally:
        gcs.close()


def test_everything_the_vehicle_sends_is_signed_with_increasing_timestamps(
        signed_fleet: tuple[Fleet, int]) -> None:
    fleet, port = signed_fleet
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(2.0)
    try:
        frames: list[bytes] = []
        deadline = time.monotonic() + 5.0
        while len(frames) < 200 and time.monotonic() < deadline:
            frames += _frames(sock.recv(65535))
    finally:
        sock.close()
    assert len(frames) >= 200
    assert all(f[2] == 1 and f[-13] == 3 and _verify(f, KEY) for f in frames)
    ts = [struct.unpack("<Q", f[-12:-6] + b"\0\0")[0] for f in frames]
    assert all(b > a for a, b in zip(ts, ts[1:], strict=False))
    rx = M.MAVLink(None, 0, 0)  # pymavlink with the key: CRCs and signatures all good
    apply_signing(rx, SigningConfig(KEY))
    assert all(m.get_type() != "BAD_DATA" and m._signed
               for f in frames for m in rx.parse_buffer(f) or [])
    ids = {f[7] | f[8] << 8 | f[9] << 16 for f in frames}
    assert {M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            M.MAVLINK_MSG_ID_ATTITUDE} <= ids


def test_unsigned_fleet_unchanged(small: Scenario) -> None:
    client_port = free_udp_port()
    f = Fleet(small, FleetOptions(speedup=5.0, local_ports=(0,) * 3,
                                  remote_ports=(client_port, 1, 1)))
    conn = open_connection(f"udpin:127.0.0.1:{client_port}", 245, 190)
    f.start()
    try:
        hb = conn.wait_heartbeat(5.0, system_id=1)
        assert hb is not None and not getattr(hb, "_signed", False)
        assert bytes(hb.get_msgbuf())[2] == 0
        items = _mission(small)
        client = MissionClient(conn, target_system=1)
        client.upload(items)
        assert compare_plans(items, client.download()) == []
        assert f.vehicles[0].stats.signing.accepted == 0
    finally:
        f.stop()
        conn.close()


# --------------------------------------------------------------------------- command line

def test_cli_key_file_becomes_the_fleet_key(tmp_path: Path) -> None:
    key = tmp_path / "k"
    write_key(key, KEY)
    args = build_parser().parse_args(["small", "--key", str(key)])
    assert options_from_args(args).signing_key == KEY
    assert options_from_args(build_parser().parse_args(["small"])).signing_key is None


def test_cli_bad_key_file_is_an_input_error_naming_it(tmp_path: Path) -> None:
    bad = tmp_path / "bad.key"
    bad.write_bytes(b"too short")
    for path in (bad, tmp_path / "missing.key"):
        args = build_parser().parse_args(["small", "--key", str(path)])
        with pytest.raises(InputError, match=path.name):
            options_from_args(args)
