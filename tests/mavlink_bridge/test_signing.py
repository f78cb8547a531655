"""MAVLink 2 signing at the bridge (MAVLINK.md 6): key files, rejections, replay window."""

from __future__ import annotations

import hashlib

import pytest

from mavlink_bridge.connection import MavConnection
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.link import LinkConfig, sim_pair
from mavlink_bridge.signing import (
    SigningConfig,
    SigningKeyError,
    apply_signing,
    load_key,
    timestamp_now,
    write_key,
)
from tests.mavlink_bridge.helpers import make_mission, sim_rig

KEY = hashlib.sha256(b"mavplan test key").digest()
OTHER = hashlib.sha256(b"someone else").digest()


class Buf:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b

    def take(self) -> bytes:
        out = bytes(self.data)
        self.data.clear()
        return out


def sender(key: bytes | None, sysid: int = 1, link_id: int = 0, ts: int | None = None):
    out = Buf()
    mav = mavlink.MAVLink(out, srcSystem=sysid, srcComponent=1)
    if key is not None:
        apply_signing(mav, SigningConfig(key, link_id=link_id))
        if ts is not None:
            mav.signing.timestamp = ts
    return mav, out


@pytest.fixture
def rx() -> MavConnection:
    _, a, _b = sim_pair()
    return MavConnection(a, 245, 190, signing=SigningConfig(KEY))


def test_signed_accepted(rx) -> None:
    mav, out = sender(KEY)
    mav.heartbeat_send(2, 12, 0, 0, 3)
    [msg] = rx.feed(out.take())
    assert msg._signed and rx.guard.stats.accepted_signed == 1


def test_unsigned_rejected_and_counted(rx) -> None:
    mav, out = sender(None)
    mav.heartbeat_send(2, 12, 0, 0, 3)
    assert rx.feed(out.take()) == []
    assert rx.stats.unsigned == 1 and rx.stats.rejected_signing == 1


def test_wrong_key_rejected_and_counted(rx) -> None:
    mav, out = sender(OTHER)
    mav.heartbeat_send(2, 12, 0, 0, 3)
    assert rx.feed(out.take()) == []
    assert rx.stats.bad_signature == 1


def test_replay_rejected_and_counted(rx) -> None:
    mav, out = sender(KEY)
    mav.heartbeat_send(2, 12, 0, 0, 3)
    pkt = out.take()
    assert len(rx.feed(pkt)) == 1
    assert rx.feed(pkt) == []
    assert rx.stats.replayed == 1
    mav.heartbeat_send(2, 12, 0, 0, 3)
    assert len(rx.feed(out.take())) == 1  # the next genuine packet still passes


def test_old_new_stream_rejected_as_replay(rx) -> None:
    mav, out = sender(KEY, sysid=9, ts=timestamp_now() - 10 * 60 * 100_000)  # 10 min old
    mav.heartbeat_send(2, 12, 0, 0, 3)
    assert rx.feed(out.take()) == []
    assert rx.stats.replayed == 1


def test_forged_future_timestamp_does_not_block_genuine_packets(rx) -> None:
    """pymavlink stores the timestamp before checking the hash (MAVLINK.md 6.2)."""
    genuine, gout = sender(KEY, sysid=1, link_id=0)
    genuine.heartbeat_send(2, 12, 0, 0, 3)
    assert len(rx.feed(gout.take())) == 1
    forger, fout = sender(OTHER, sysid=1, link_id=0, ts=timestamp_now() + 10**9)
    forger.heartbeat_send(2, 12, 0, 0, 3)
    assert rx.feed(fout.take()) == []
    assert rx.stats.bad_signature == 1
    for _ in range(3):
        genuine.heartbeat_send(2, 12, 0, 0, 3)
        assert len(rx.feed(gout.take())) == 1
    assert rx.stats.replayed == 0


def test_tampered_payload_rejected(rx) -> None:
    mav, out = sender(KEY)
    mav.heartbeat_send(2, 12, 0, 0, 3)
    pkt = bytearray(out.take())
    pkt[-1] ^= 0x01
    assert rx.feed(bytes(pkt)) == []
    assert rx.stats.bad_signature == 1


def test_allow_unsigned_whitelist_does_not_admit_bad_signatures() -> None:
    _, a, _b = sim_pair()
    rx = MavConnection(a, 245, 190, signing=SigningConfig(
        KEY, allow_unsigned=lambda mid: mid == mavlink.MAVLINK_MSG_ID_RADIO_STATUS))
    un, uout = sender(None)
    un.radio_status_send(0, 0, 0, 0, 0, 0, 0)
    assert [m.get_type() for m in rx.feed(uout.take())] == ["RADIO_STATUS"]
    bad, bout = sender(OTHER)
    bad.radio_status_send(0, 0, 0, 0, 0, 0, 0)
    assert rx.feed(bout.take()) == []
    assert rx.stats.bad_signature == 1


def test_signed_upload_over_bad_link_and_duplicates_counted_as_replays() -> None:
    cfg = LinkConfig(loss=0.2, dup=0.2, reorder=0.1, latency_ms=5, seed=2)
    r = sim_rig(cfg, gcs_signing=SigningConfig(KEY, link_id=1),
                veh_signing=SigningConfig(KEY, link_id=2))
    items = make_mission(20)
    r.client.upload(items)
    assert r.client.download() == r.vehicle.plans[0] == items
    assert r.gcs.stats.replayed > 0 and r.veh.stats.replayed > 0  # link duplicates
    assert r.gcs.stats.unsigned == r.veh.stats.unsigned == 0


def test_unsigned_vehicle_is_not_heard_by_signed_gcs() -> None:
    from mavlink_bridge.mission_client import MissionClient, MissionTimeout, MissionTiming

    r = sim_rig(gcs_signing=SigningConfig(KEY))
    fast = MissionClient(r.gcs, 1, 1, MissionTiming(max_retries=1))
    with pytest.raises(MissionTimeout):
        fast.upload(make_mission(3))
    assert r.gcs.stats.unsigned > 0


def test_key_file_formats(tmp_path) -> None:
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex().upper() + "\n")
    assert load_key(raw) == KEY == load_key(hexf)
    made = write_key(tmp_path / "new.key")
    assert load_key(tmp_path / "new.key") == made and len(made) == 32
    assert (tmp_path / "new.key").stat().st_mode & 0o777 == 0o600


@pytest.mark.parametrize("content", [b"", b"short", b"z" * 64, KEY + b"x", KEY.hex()[:-1].encode()])
def test_bad_key_file_error_names_the_file(tmp_path, content: bytes) -> None:
    p = tmp_path / "bad.key"
    p.write_bytes(content)
    with pytest.raises(SigningKeyError, match="bad.key"):
        load_key(p)


def test_missing_key_file_error_names_the_file(tmp_path) -> None:
    with pytest.raises(SigningKeyError, match="nope.key"):
        load_key(tmp_path / "nope.key")


def test_forged_single_frame_datagrams_refused_before_parsing(rx, monkeypatch) -> None:
    """An unsigned or badly signed datagram is refused from its header and hash: the
    parser never sees it (a flood of them costs no CRC in Python)."""
    parsed = []
    real = rx.mav.parse_char
    monkeypatch.setattr(rx.mav, "parse_char", lambda b: parsed.append(b) or real(b))
    for key in (None, OTHER):
        mav, out = sender(key)
        mav.heartbeat_send(2, 12, 0, 0, 3)
        assert rx.feed(out.take()) == []
    assert parsed == [] and rx.stats.unsigned == 1 and rx.stats.bad_signature == 1
    mav, out = sender(KEY)
    mav.heartbeat_send(2, 12, 0, 0, 3)
    assert len(rx.feed(out.take())) == 1 and parsed


def test_recv_reads_past_a_run_of_bad_datagrams_to_a_good_one() -> None:
    sched, a, b = sim_pair()
    rx = MavConnection(a, 245, 190, signing=SigningConfig(KEY))
    forger, fout = sender(OTHER)
    genuine, gout = sender(KEY)
    for _ in range(50):
        forger.heartbeat_send(2, 12, 0, 0, 3)
        b.write(fout.take())
    genuine.heartbeat_send(2, 12, 0, 0, 3)
    b.write(gout.take())
    sched.run_until(lambda: False, sched.now() + 0.1)   # deliver everything in flight
    msg = rx.recv(0.0)
    assert msg is not None and msg.get_type() == "HEARTBEAT" and rx.stats.bad_signature == 50
