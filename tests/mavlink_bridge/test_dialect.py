"""The patched dialect: upstream extension fields, wire compatible with stock pymavlink."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as stock

from mavlink_bridge.dialect import DIALECT_NAME, crc_extra, mavlink, use_with_mavutil
from mavlink_bridge.dialect.patch_xml import patch_common

REPO = Path(__file__).resolve().parents[2]


class Buf:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b


def test_mavlink2_forced() -> None:
    assert os.environ.get("MAVLINK20") == "1"
    assert mavlink.WIRE_PROTOCOL_VERSION == "2.0"


def test_extension_fields_present() -> None:
    assert mavlink.MAVLink_mission_count_message.fieldnames[-1] == "opaque_id"
    assert mavlink.MAVLink_mission_ack_message.fieldnames[-1] == "opaque_id"
    assert mavlink.MAVLink_mission_current_message.fieldnames[-3:] == [
        "mission_id", "fence_id", "rally_points_id"]
    assert mavlink.MAVLINK_MSG_ID_PROTOCOL_VERSION == 300


def test_crc_extra_identical_to_stock_for_every_common_message() -> None:
    for msg_id, cls in stock.mavlink_map.items():
        assert crc_extra(msg_id) == cls.crc_extra, cls.msgname
    assert (crc_extra(44), crc_extra(47), crc_extra(42), crc_extra(300)) == (221, 153, 28, 217)


def test_stock_pymavlink_decodes_our_frames_and_we_decode_its() -> None:
    out = Buf()
    mavlink.MAVLink(out, 1, 1).mission_current_send(3, 10, 3, 1, 111, 222, 333)
    msg = stock.MAVLink(None, 2, 1).parse_buffer(bytes(out.data))[0]
    assert (msg.seq, msg.total) == (3, 10)
    out2 = Buf()
    stock.MAVLink(out2, 1, 1).mission_ack_send(1, 1, 0, 2)
    back = mavlink.MAVLink(None, 2, 1).parse_buffer(bytes(out2.data))[0]
    assert (back.mission_type, back.opaque_id) == (2, 0)


def test_opaque_id_round_trip() -> None:
    out = Buf()
    mavlink.MAVLink(out, 1, 1).mission_count_send(245, 190, 12, 1, 0xCAFEF00D)
    msg = mavlink.MAVLink(None, 2, 1).parse_buffer(bytes(out.data))[0]
    assert (msg.count, msg.mission_type, msg.opaque_id) == (12, 1, 0xCAFEF00D)


def test_mavutil_uses_the_dialect() -> None:
    mavutil = use_with_mavutil()
    assert mavutil.mavlink is mavlink and mavutil.current_dialect == DIALECT_NAME


def test_patch_is_idempotent_and_matches_committed_xml() -> None:
    import pymavlink

    src = Path(pymavlink.__file__).parent / "dialects" / "v20" / "common.xml"
    patched = patch_common(src.read_text(encoding="utf-8"))
    assert patch_common(patched) == patched
    committed = (REPO / "mavlink_bridge" / "dialect" / "common.xml").read_text(encoding="utf-8")
    assert committed == patched


def test_fresh_generation_by_two_processes_at_once(tmp_path: Path) -> None:
    env = {**os.environ, "MAVPLAN_DIALECT_DIR": str(tmp_path), "PYTHONPATH": str(REPO)}
    code = ("from mavlink_bridge.dialect import mavlink; "
            "print(mavlink.__file__, mavlink.MAVLink_mission_ack_message.crc_extra)")
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    for out, _err in outs:
        assert out.split() == [str(tmp_path / f"{DIALECT_NAME}.py"), "153"]
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".py"] == [f"{DIALECT_NAME}.py"]
