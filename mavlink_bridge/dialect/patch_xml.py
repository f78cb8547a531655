"""Re-create the patched XML in this directory from pymavlink 2.4.50's bundled XML.

Why: pymavlink 2.4.50's common.xml predates mavlink/mavlink #2012 (2023-11) and #2318
(2025-10), so it lacks MISSION_COUNT.opaque_id, MISSION_ACK.opaque_id,
MISSION_CURRENT.mission_id/fence_id/rally_points_id and PROTOCOL_VERSION (300)
(docs/protocol.md#messages). The patch only appends *extension* fields (not part of
CRC_EXTRA) and adds one whole message with upstream's field list, so the result stays
wire compatible with stock pymavlink, PX4, QGC and MAVSDK (docs/protocol.md#1-dialect).

The patched common.xml/standard.xml/minimal.xml are committed next to this script; run
`python -m mavlink_bridge.dialect.patch_xml` only to re-derive them (e.g. after a pymavlink
upgrade). The patch is plain text insertion so the upstream layout stays diffable.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
MARK = "<!-- mavplan patch: fields from upstream mavlink/mavlink common.xml -->"

_OPAQUE_COUNT = (
    '      <field type="uint32_t" name="opaque_id" invalid="0">Id of current on-vehicle '
    "mission, fence, or rally point plan (on download from vehicle).\n        This field is used "
    "when downloading a plan from a vehicle to a GCS.\n        0 on upload to the vehicle from "
    "GCS.\n        0 if plan ids are not supported.\n        The current on-vehicle plan ids are "
    "streamed in `MISSION_CURRENT`, allowing a GCS to determine if any part of the plan has "
    "changed and needs to be re-uploaded.\n        The ids are recalculated by the vehicle when "
    "any part of the on-vehicle plan changes (when a new plan is uploaded, the vehicle returns "
    "the new id to the GCS in MISSION_ACK).\n      </field>\n"
)
_OPAQUE_ACK = (
    '      <field type="uint32_t" name="opaque_id" invalid="0">Id of new on-vehicle mission, '
    "fence, or rally point plan (on upload to vehicle).\n        The id is calculated and "
    "returned by a vehicle when a new plan is uploaded by a GCS.\n        The only requirement "
    "on the id is that it must change when there is any change to the on-vehicle plan type "
    "(there is no requirement that the id be globally unique).\n        0 on download from the "
    "vehicle to the GCS (on download the ID is set in MISSION_COUNT).\n        0 if plan ids are "
    "not supported.\n        The current on-vehicle plan ids are streamed in `MISSION_CURRENT`, "
    "allowing a GCS to determine if any part of the plan has changed and needs to be "
    "re-uploaded.\n      </field>\n"
)
_CURRENT_IDS = (
    '      <field type="uint32_t" name="mission_id" invalid="0">Id of current on-vehicle '
    "mission plan, or 0 if IDs are not supported or there is no mission loaded. GCS can use "
    "this to track changes to the mission plan type. The same value is returned on mission "
    "upload (in the MISSION_ACK).</field>\n"
    '      <field type="uint32_t" name="fence_id" invalid="0">Id of current on-vehicle fence '
    "plan, or 0 if IDs are not supported or there is no fence loaded. GCS can use this to track "
    "changes to the fence plan type. The same value is returned on fence upload (in the "
    "MISSION_ACK).</field>\n"
    '      <field type="uint32_t" name="rally_points_id" invalid="0">Id of current on-vehicle '
    "rally point plan, or 0 if IDs are not supported or there are no rally points loaded. GCS "
    "can use this to track changes to the rally point plan type. The same value is returned on "
    "rally point upload (in the MISSION_ACK).</field>\n"
)
_PROTOCOL_VERSION = (
    '    <message id="300" name="PROTOCOL_VERSION">\n'
    "      <description>Version and capability of protocol version. This message can be "
    "requested with MAV_CMD_REQUEST_MESSAGE and is used as part of the handshaking to establish "
    "which MAVLink version should be used on the network. Every node should respond to a "
    "request for PROTOCOL_VERSION to enable the handshaking. Library implementers should "
    "consider adding this into the default decoding state machine to allow the protocol core "
    "to respond directly.</description>\n"
    '      <field type="uint16_t" name="version">Currently active MAVLink version number * 100: '
    "v1.0 is 100, v2.0 is 200, etc.</field>\n"
    '      <field type="uint16_t" name="min_version">Minimum MAVLink version supported</field>\n'
    '      <field type="uint16_t" name="max_version">Maximum MAVLink version supported (set to '
    "the same value as version by default)</field>\n"
    '      <field type="uint8_t[8]" name="spec_version_hash">The first 8 bytes (not characters '
    "printed in hex!) of the git hash.</field>\n"
    '      <field type="uint8_t[8]" name="library_version_hash">The first 8 bytes (not '
    "characters printed in hex!) of the git hash.</field>\n"
    "    </message>\n"
)


def _insert_before_message_end(text: str, name: str, fields: str) -> str:
    """Append `fields` as the last lines of message `name` (after its existing extensions)."""
    start = text.index(f'name="{name}">')
    end = text.index("    </message>", start)
    if "<extensions/>" not in text[start:end]:
        raise RuntimeError(f"{name} has no <extensions/>: cannot add extension fields")
    return text[:end] + fields + text[end:]


def patch_common(text: str) -> str:
    if MARK in text:
        return text
    text = _insert_before_message_end(text, "MISSION_COUNT", _OPAQUE_COUNT)
    text = _insert_before_message_end(text, "MISSION_ACK", _OPAQUE_ACK)
    text = _insert_before_message_end(text, "MISSION_CURRENT", _CURRENT_IDS)
    if 'name="PROTOCOL_VERSION"' not in text:
        anchor = text.index('    <message id="310" name="UAVCAN_NODE_STATUS">')
        text = text[:anchor] + _PROTOCOL_VERSION + text[anchor:]
    head_end = text.index("\n", text.index("<mavlink>")) + 1
    return text[:head_end] + "  " + MARK + "\n" + text[head_end:]


def _write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def main() -> int:
    import pymavlink

    src = Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"
    for name in ("minimal.xml", "standard.xml"):
        _write(HERE / name, (src / name).read_text(encoding="utf-8"))
    _write(HERE / "common.xml", patch_common((src / "common.xml").read_text(encoding="utf-8")))
    print(f"patched XML written to {HERE}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
