"""`QGC WPL 110` text files (MAVLINK.md section 5.2).

Line 1 is `QGC WPL 110`; each further line has 12 tab-separated columns
INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT/X LON/Y ALT/Z AUTOCONTINUE, and row 0 is the
home position (ArduPilot / Mission Planner convention, which QGC's loader follows).

- ArduPilot missions already start with the seq-0 home placeholder, so row N is seq N.
- PX4 missions have no home item: we write a home row (NAV_WAYPOINT, frame 0, the UAV's
  start) and row N is seq N - 1; reading with autopilot "px4" drops row 0 again.
- Fence lists (`uav<ID>.fence.waypoints`) use the same layout: row 0 home, then the FENCE
  items (commands 5000-5004) with row N = fence seq N - 1. No standard exists for fence
  text files (MAVLINK.md 5.2), so this is our convention; the reader recognises a fence
  file by its commands and gives its items mission_type FENCE. Rally lists likewise (5100).

Numbers: lat/lon of global frames in degrees with 7 decimals, which is exactly the degE7
integer (pymavlink's 6 decimals are not enough); other frames write x/y as the integer
they are. Params and altitude use Python's shortest round-trip repr ("nan" for NaN), so
write -> read -> write is bit-exact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mission_planner.errors import MissionFileError
from mission_planner.mission_items import (
    CMD_NAV_RALLY_POINT,
    FENCE_COMMANDS,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
    f32,
    home_item,
)
from mission_planner.plan_file import GLOBAL_FRAMES_ALL, atomic_write_text

HEADER = "QGC WPL 110"
COLUMNS = ("INDEX", "CURRENT", "FRAME", "COMMAND", "P1", "P2", "P3", "P4", "LAT", "LON", "ALT",
           "AUTOCONTINUE")


@dataclass(frozen=True)
class WplData:
    """items: the mission (or fence / rally) list; home: row 0's (lat, lon, alt)."""

    items: list[MissionItem]
    home: tuple[float, float, float]
    mission_type: int = MISSION_TYPE_MISSION


def _f(v: float) -> str:
    if math.isinf(v):
        raise ValueError(f"cannot write an infinite value ({v}) into a WPL file")
    return "nan" if math.isnan(v) else repr(float(v))


def _row(index: int, it: MissionItem) -> str:
    if it.frame in GLOBAL_FRAMES_ALL:
        x, y = f"{it.x / 1e7:.7f}", f"{it.y / 1e7:.7f}"
    else:
        x, y = str(it.x), str(it.y)
    cols = [str(index), str(it.current), str(it.frame), str(it.command), _f(it.param1),
            _f(it.param2), _f(it.param3), _f(it.param4), x, y, _f(it.z), str(it.autocontinue)]
    return "\t".join(cols)


def format_wpl(items: Sequence[MissionItem], home: tuple[float, float, float],
               autopilot: str = "px4", src: str = "<wpl>") -> str:
    """WPL text; see the module docstring for how row 0 is chosen."""
    items = list(items)
    own_home = (autopilot == "ardupilot" and bool(items)
                and all(it.mission_type == MISSION_TYPE_MISSION for it in items))
    rows = list(enumerate(items)) if own_home else \
        [(0, home_item(home))] + [(i + 1, it) for i, it in enumerate(items)]
    lines = [HEADER]
    for index, it in rows:
        try:
            lines.append(_row(index, it))
        except ValueError as exc:
            raise MissionFileError(f"{src}: row {index}: {exc}") from None
    return "\n".join(lines) + "\n"


def write_wpl(path: Path | str, items: Sequence[MissionItem], home: tuple[float, float, float],
              autopilot: str = "px4") -> None:
    atomic_write_text(Path(path), format_wpl(items, home, autopilot, str(path)))


def _parse_row(src: str, lineno: int, line: str) -> tuple[int, MissionItem]:
    fields = line.split("\t")
    if len(fields) != 12:
        fields = line.split()
    if len(fields) != 12:
        raise MissionFileError(f"{src}: line {lineno}: expected 12 tab-separated fields "
                               f"({' '.join(COLUMNS)}), got {len(fields)}")

    def num(i: int) -> float:
        try:
            return float(fields[i])
        except ValueError:
            raise MissionFileError(f"{src}: line {lineno}: field {COLUMNS[i]}: not a number: "
                                   f"{fields[i]!r}") from None

    def integer(i: int) -> int:
        v = num(i)
        if not math.isfinite(v) or v != int(v):
            raise MissionFileError(f"{src}: line {lineno}: field {COLUMNS[i]}: not an integer: "
                                   f"{fields[i]!r}")
        return int(v)

    index, current, frame, command = integer(0), integer(1), integer(2), integer(3)
    autocontinue = integer(11)
    if frame in GLOBAL_FRAMES_ALL:
        lat, lon = num(8), num(9)
        if not (math.isfinite(lat) and math.isfinite(lon)):
            raise MissionFileError(f"{src}: line {lineno}: field LAT/LON: not finite")
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    else:
        x, y = integer(8), integer(9)
    if not (-2**31 <= x < 2**31):
        raise MissionFileError(f"{src}: line {lineno}: field LAT: out of range: {fields[8]!r}")
    if not (-2**31 <= y < 2**31):
        raise MissionFileError(f"{src}: line {lineno}: field LON: out of range: {fields[9]!r}")
    item = MissionItem(seq=index, frame=frame, command=command, current=current,
                       autocontinue=autocontinue, param1=f32(num(4)), param2=f32(num(5)),
                       param3=f32(num(6)), param4=f32(num(7)), x=x, y=y, z=f32(num(10)),
                       mission_type=MISSION_TYPE_MISSION)
    return index, item


def parse_wpl(text: str, src: str = "<wpl>", autopilot: str = "px4") -> WplData:
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None or lines[first].strip() != HEADER:
        got = lines[first].strip() if first is not None else "an empty file"
        raise MissionFileError(f"{src}: line {(first or 0) + 1}: expected header {HEADER!r}, "
                               f"got {got!r}")
    rows: list[MissionItem] = []
    for n, line in enumerate(lines[first + 1:], start=first + 2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        _, item = _parse_row(src, n, line)
        rows.append(item)
    if not rows:
        raise MissionFileError(f"{src}: line {first + 2}: no home row (row 0) after the header")
    h = rows[0]
    home = (h.x / 1e7, h.y / 1e7, h.z)
    rest = rows[1:]
    if rest and all(it.command in FENCE_COMMANDS for it in rest):
        return WplData([_retype(it, MISSION_TYPE_FENCE, 1) for it in rest], home,
                       MISSION_TYPE_FENCE)
    if rest and all(it.command == CMD_NAV_RALLY_POINT for it in rest):
        return WplData([_retype(it, MISSION_TYPE_RALLY, 1) for it in rest], home,
                       MISSION_TYPE_RALLY)
    if autopilot == "ardupilot":
        return WplData(rows, home)
    return WplData([_retype(it, MISSION_TYPE_MISSION, 1) for it in rest], home)


def _retype(it: MissionItem, mission_type: int, offset: int) -> MissionItem:
    return MissionItem(seq=it.seq - offset, frame=it.frame, command=it.command,
                       current=it.current, autocontinue=it.autocontinue, param1=it.param1,
                       param2=it.param2, param3=it.param3, param4=it.param4, x=it.x, y=it.y,
                       z=it.z, mission_type=mission_type)


def read_wpl(path: Path | str, autopilot: str = "px4") -> WplData:
    p = Path(path)
    try:
        text = p.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{p}: cannot read: {exc}") from None
    return parse_wpl(text, str(p), autopilot)
