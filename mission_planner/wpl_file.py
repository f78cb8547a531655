"""`QGC WPL 110` text files (docs/missions.md#qgc-wpl-110-waypoints).

Line 1 is `QGC WPL 110`; each further line has 12 tab-separated columns
INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT/X LON/Y ALT/Z AUTOCONTINUE, and row 0 is the
home position (ArduPilot / Mission Planner convention, which QGC's loader follows).

- ArduPilot missions already start with the seq-0 home placeholder, so row N is seq N.
- PX4 missions have no home item: we write a home row (NAV_WAYPOINT, frame 0, the UAV's
  start) and row N is seq N - 1; reading with autopilot "px4" drops row 0 again.
- Fence lists (`uav<ID>.fence.waypoints`) use the same layout: row 0 home, then the FENCE
  items (commands 5000-5004) with row N = fence seq N - 1. No standard exists for fence
  text files (docs/missions.md#qgc-wpl-110-waypoints), so this is our convention; the reader
  recognises a fence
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


@dataclass(frozen=True)
class WplRow:
    """One data row as far as it could be read.

    `index` is the row's position after the header (0 = home), `line` its line number.
    Fields the reader could not accept hold neutral values in `item` and are named in
    `bad` ("*" when the row has the wrong number of columns); `defects` says why.
    """

    index: int
    line: int
    item: MissionItem
    bad: frozenset[str] = frozenset()
    defects: tuple[str, ...] = ()


@dataclass(frozen=True)
class WplScan:
    """Every row of a WPL file, read without stopping at the first defect."""

    src: str
    rows: list[WplRow]
    header_line: int

    @property
    def mission_type(self) -> int:
        """FENCE or RALLY when every readable row after home has such a command."""
        rest = [r.item.command for r in self.rows[1:] if not ({"*", "command"} & r.bad)]
        if rest and all(c in FENCE_COMMANDS for c in rest):
            return MISSION_TYPE_FENCE
        if rest and all(c == CMD_NAV_RALLY_POINT for c in rest):
            return MISSION_TYPE_RALLY
        return MISSION_TYPE_MISSION


_FIELD_OF = {0: "seq", 1: "current", 2: "frame", 3: "command", 4: "param1", 5: "param2",
             6: "param3", 7: "param4", 8: "x", 9: "y", 10: "z", 11: "autocontinue"}


class _RowReader:
    """Reads one row's fields, recording (not raising) what it cannot accept."""

    def __init__(self, fields: list[str]) -> None:
        self.fields = fields
        self.bad: set[str] = set()
        self.defects: list[str] = []

    def _refuse(self, i: int, msg: str) -> None:
        self.bad.add(_FIELD_OF[i])
        self.defects.append(f"field {COLUMNS[i]}: {msg}")

    def num(self, i: int, default: float = 0.0) -> float:
        try:
            return float(self.fields[i])
        except ValueError:
            self._refuse(i, f"not a number: {self.fields[i]!r}")
            return default

    def integer(self, i: int, default: int = 0) -> int:
        try:
            v = float(self.fields[i])
        except ValueError:
            self._refuse(i, f"not a number: {self.fields[i]!r}")
            return default
        if not math.isfinite(v) or v != int(v):
            self._refuse(i, f"not an integer: {self.fields[i]!r}")
            return default
        if not -2**31 <= v < 2**31:
            self._refuse(i, f"out of range: {self.fields[i]!r}")
            return default
        return int(v)

    def coordinate(self, i: int, global_frame: bool) -> int:
        """degE7 for a global frame (the reader's limit is int32), else the raw integer."""
        if not global_frame:
            return self.integer(i)
        deg = self.num(i)
        if not math.isfinite(deg):
            self._refuse(i, f"not finite: {self.fields[i]!r}")
            return 0
        e7 = int(round(deg * 1e7))
        if not -2**31 <= e7 < 2**31:
            limit = 90 if i == 8 else 180
            self._refuse(i, f"out of range: {self.fields[i]!r} (must be in "
                            f"[-{limit}, {limit}])")
            return 0
        return e7


def _scan_row(index: int, lineno: int, line: str) -> WplRow:
    fields = line.split("\t")
    if len(fields) != 12:
        fields = line.split()
    if len(fields) != 12:
        placeholder = MissionItem(seq=index, frame=0, command=0, current=0, autocontinue=1,
                                  param1=0.0, param2=0.0, param3=0.0, param4=0.0, x=0, y=0,
                                  z=0.0)
        return WplRow(index, lineno, placeholder, frozenset({"*"}),
                      (f"expected 12 tab-separated fields ({' '.join(COLUMNS)}), "
                       f"got {len(fields)}",))
    r = _RowReader(fields)
    seq, current, frame = r.integer(0, index), r.integer(1), r.integer(2)
    command, autocontinue = r.integer(3), r.integer(11, 1)
    global_frame = frame in GLOBAL_FRAMES_ALL or "frame" in r.bad
    x, y = r.coordinate(8, global_frame), r.coordinate(9, global_frame)
    item = MissionItem(seq=seq, frame=frame, command=command, current=current,
                       autocontinue=autocontinue, param1=f32(r.num(4)), param2=f32(r.num(5)),
                       param3=f32(r.num(6)), param4=f32(r.num(7)), x=x, y=y, z=f32(r.num(10)),
                       mission_type=MISSION_TYPE_MISSION)
    return WplRow(index, lineno, item, frozenset(r.bad), tuple(r.defects))


def scan_wpl(text: str, src: str = "<wpl>") -> WplScan:
    """Read every row, keeping per-row defects (`mavplan check` lists them all).

    Raises
    ------
    MissionFileError : when the file has no `QGC WPL 110` header.
    """
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None or lines[first].strip() != HEADER:
        got = lines[first].strip()[:60] if first is not None else "an empty file"
        raise MissionFileError(f"{src}: line {(first or 0) + 1}: expected header {HEADER!r}, "
                               f"got {got!r}")
    rows: list[WplRow] = []
    for n, line in enumerate(lines[first + 1:], start=first + 2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        rows.append(_scan_row(len(rows), n, line))
    return WplScan(src, rows, first + 1)


def parse_wpl(text: str, src: str = "<wpl>", autopilot: str = "px4") -> WplData:
    """The file's mission (or fence / rally) list; MissionFileError at the first defect."""
    scan = scan_wpl(text, src)
    for row in scan.rows:
        if row.defects:
            raise MissionFileError(f"{src}: line {row.line}: {row.defects[0]}")
    if not scan.rows:
        raise MissionFileError(f"{src}: line {scan.header_line + 1}: no home row (row 0) "
                               f"after the header")
    rows = [r.item for r in scan.rows]
    h = rows[0]
    home = (h.x / 1e7, h.y / 1e7, h.z)
    rest = rows[1:]
    mtype = scan.mission_type
    if mtype != MISSION_TYPE_MISSION:
        return WplData([_retype(it, mtype, 1) for it in rest], home, mtype)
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
