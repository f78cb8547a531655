"""`mavplan convert` and `mavplan check`, plus the per-UAV mission files of `mavplan plan`.

File kinds are chosen by extension: `.plan` (QGroundControl JSON) or `.waypoints` /
`.txt` (QGC WPL 110). docs/missions.md describes formats and rules.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mission_planner.errors import InputError
from mission_planner.geofence import build_fence
from mission_planner.geojson_file import write_geojson
from mission_planner.kml_file import write_kml
from mission_planner.map_features import mission_features
from mission_planner.mission_builder import build_mission
from mission_planner.mission_check import Problem, check
from mission_planner.mission_items import (
    AUTOPILOTS,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission_planner.plan_file import (
    PlanData,
    make_plan,
    read_plan,
    read_text,
    scan_plan,
    write_plan,
)
from mission_planner.scenario import Cell, Scenario
from mission_planner.wpl_file import read_wpl, scan_wpl, write_wpl

log = logging.getLogger(__name__)

PLAN_EXT = (".plan",)
WPL_EXT = (".waypoints", ".txt", ".wpl")
MAP_EXT = {".geojson": "geojson", ".kml": "kml"}  # convert's outputs only


def file_kind(path: Path, flag: str) -> str:
    ext = path.suffix.lower()
    if ext in PLAN_EXT:
        return "plan"
    if ext in WPL_EXT:
        return "wpl"
    raise InputError(f"{flag} {path}: unknown extension {ext or '(none)'!r}; use .plan "
                     f"(QGroundControl) or .waypoints (QGC WPL 110)")


def output_kind(path: Path) -> str:
    """convert's OUT: a mission file kind, or a map ("geojson", "kml")."""
    ext = path.suffix.lower()
    if ext in MAP_EXT:
        return MAP_EXT[ext]
    if ext in PLAN_EXT or ext in WPL_EXT:
        return file_kind(path, "OUT")
    raise InputError(f"OUT {path}: unknown extension {ext or '(none)'!r}; use .plan "
                     f"(QGroundControl), .waypoints (QGC WPL 110), .geojson or .kml")


def fence_path_for(path: Path) -> Path:
    """uav1.waypoints -> uav1.fence.waypoints."""
    return path.with_name(f"{path.stem}.fence{path.suffix}")


def load_mission_file(path: Path, autopilot: str | None) -> PlanData:
    """Any mission file as PlanData (a WPL file fills one of the three lists)."""
    if file_kind(path, "FILE") == "plan":
        return read_plan(path, autopilot)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    ap = autopilot or "px4"
    data = read_wpl(path, ap)
    lists: dict[int, list[MissionItem]] = {MISSION_TYPE_MISSION: [], MISSION_TYPE_FENCE: [],
                                           MISSION_TYPE_RALLY: []}
    lists[data.mission_type] = data.items
    return make_plan(lists[MISSION_TYPE_MISSION], data.home, ap, lists[MISSION_TYPE_FENCE],
                     lists[MISSION_TYPE_RALLY])


# --------------------------------------------------------------------------- check

# A field the reader could not accept also hides the problems that follow from the neutral
# value it put there (a bad frame makes any frame/command/position complaint meaningless).
_HIDES = {"frame": {"frame", "command", "x", "y", "position"},
          "command": {"frame", "command", "x", "y", "position", "param4"},
          "x": {"x", "position"}, "y": {"y", "position"}, "position": {"x", "y", "position"}}


def _hidden(prob: Problem, bad: frozenset[str] | set[str]) -> bool:
    if "*" in bad:
        return True
    return any(prob.field in _HIDES.get(b, {b}) for b in bad)


@dataclass(frozen=True)
class CheckReport:
    """What `mavplan check` prints: the defect lines, the counts, the rules used."""

    lines: list[str]
    autopilot: str
    counts: tuple[int, int, int]  # mission, fence, rally items


def _check_wpl(path: Path, autopilot: str | None) -> CheckReport:
    scan = scan_wpl(read_text(path), str(path))
    if not scan.rows:
        raise InputError(f"{path}: line {scan.header_line + 1}: no home row (row 0) after "
                         f"the header")
    ap = autopilot or "ardupilot"
    mtype = scan.mission_type
    items = [r.item if i == 0 else replace(r.item, mission_type=mtype)
             for i, r in enumerate(scan.rows)]
    probs = check(items, ap, mission_type=mtype, home_row=True)
    by_row: dict[int, list[str]] = {}
    for row in scan.rows:
        by_row.setdefault(row.index, []).extend(row.defects)
    extra: list[str] = []
    for p in probs:
        if p.seq >= len(scan.rows):
            extra.append(f"item {p.seq}: {p.message}")
        elif not _hidden(p, scan.rows[p.seq].bad):
            by_row.setdefault(p.seq, []).append(p.message)
    lines = [f"item {i} (line {scan.rows[i].line}): {m}"
             for i in sorted(by_row) for m in by_row[i]] + extra
    n = len(scan.rows) - (0 if ap == "ardupilot" and mtype == MISSION_TYPE_MISSION else 1)
    counts = {MISSION_TYPE_MISSION: (n, 0, 0), MISSION_TYPE_FENCE: (0, n, 0),
              MISSION_TYPE_RALLY: (0, 0, n)}[mtype]
    return CheckReport(lines, ap, counts)


def _check_plan(path: Path, autopilot: str | None) -> CheckReport:
    scan = scan_plan(read_text(path), str(path), autopilot)
    data = scan.data
    ap = autopilot or data.autopilot
    offset = 1 if data.firmware_type == MAV_AUTOPILOT_ARDUPILOTMEGA else 0
    lines: list[tuple[tuple[int, int], str]] = []
    bad: dict[tuple[str, int], set[str]] = {}
    for d in scan.defects:
        bad.setdefault((d.lst, d.index), set()).add(d.field)

    def label(lst: str, pos: int) -> str:
        if lst == "mission":
            return f"item {pos}"
        if lst == "home":
            return "plannedHomePosition"
        wheres = scan.fence_where if lst == "fence" else scan.rally_where
        where = f" ({wheres[pos]})" if pos < len(wheres) else ""
        return f"{lst} item {pos}{where}"

    order = {"plan": 0, "home": 1, "mission": 2, "fence": 3, "rally": 4}
    for d in scan.defects:
        text = str(d) if d.lst == "plan" else f"{label(d.lst, d.index)}: {d}"
        lines.append(((order[d.lst], d.index), text))
    for lst, items, mtype in (("mission", data.mission, MISSION_TYPE_MISSION),
                              ("fence", data.fence, MISSION_TYPE_FENCE),
                              ("rally", data.rally, MISSION_TYPE_RALLY)):
        for p in check(items, ap, mission_type=mtype):
            pos = p.seq - offset if lst == "mission" else p.seq
            where = ("home", 0) if lst == "mission" and pos < 0 else (lst, pos)
            if _hidden(p, bad.get(where, set())):
                continue
            lines.append(((order[where[0]], where[1]), f"{label(*where)}: {p.message}"))
    lines.sort(key=lambda t: t[0])
    counts = (len(data.mission), len(data.fence), len(data.rally))
    return CheckReport([t for _, t in lines], ap, counts)


def check_file(path: Path, autopilot: str | None = None) -> CheckReport:
    """Every defect of a mission file, as the lines `mavplan check` prints.

    Items are numbered as the file numbers them: a WPL file's row index (row 0 = home),
    a .plan's position in mission.items (fence and rally items by their position in
    the uploaded list, with the JSON path they came from).

    Raises
    ------
    InputError : when the file cannot be read at all (missing, not text, no WPL header,
        not a .plan JSON document).
    """
    if file_kind(path, "FILE") == "plan":
        return _check_plan(path, autopilot)
    return _check_wpl(path, autopilot)


def _cmd_check(args: argparse.Namespace) -> int:
    path = Path(args.file)
    report = check_file(path, args.autopilot)
    for line in report.lines:
        print(line)
    if report.lines:
        print(f"{path}: {len(report.lines)} problem(s) for {report.autopilot}")
        return 2
    m, f, r = report.counts
    print(f"OK: {path}: {m} mission item(s), {f} fence item(s), {r} rally point(s), "
          f"valid for {report.autopilot}")
    return 0


# --------------------------------------------------------------------------- convert

def convert(src: Path, dst: Path, autopilot: str | None = None) -> list[Path]:
    """Convert between .plan and WPL, or to a GeoJSON / KML map; returns the files written."""
    out_kind = output_kind(dst)
    data = load_mission_file(src, autopilot)
    ap = autopilot or data.autopilot
    if ap != data.autopilot:
        data = make_plan(data.mission, data.home, ap, data.fence, data.rally,
                         data.cruise_speed, data.hover_speed)
    written: list[Path] = []
    if out_kind in ("geojson", "kml"):
        features = mission_features(data, str(src))
        if out_kind == "geojson":
            write_geojson(dst, features, src.stem)
        else:
            write_kml(dst, features, src.stem)
        written.append(dst)
    elif out_kind == "plan":
        write_plan(dst, data)
        written.append(dst)
    else:
        if data.mission or not (data.fence or data.rally):
            write_wpl(dst, data.mission, data.home, ap)
            written.append(dst)
        if data.fence:
            fpath = fence_path_for(dst) if written else dst
            write_wpl(fpath, data.fence, data.home, ap)
            written.append(fpath)
        if data.rally:
            log.warning("%s: %d rally point(s) are not written to WPL output", src,
                        len(data.rally))
    return written


def _cmd_convert(args: argparse.Namespace) -> int:
    src, dst = Path(args.input), Path(args.output)
    file_kind(src, "IN")
    output_kind(dst)
    if not src.exists():
        raise InputError(f"IN {src}: no such file")
    for p in convert(src, dst, args.autopilot):
        print(f"wrote {p}")
    return 0


# --------------------------------------------------------------------------- plan outputs

def write_mission_outputs(scenario: Scenario, paths: dict[int, list[Cell]],
                          known_occupied: list[Cell], out_dir: Path,
                          autopilot: str = "px4") -> list[Path]:
    """Per UAV: uav<ID>.plan, uav<ID>.waypoints and uav<ID>.fence.waypoints (if fenced).

    The fence (scenario.geofence: enabled, n1_ring, inclusion) comes from the known
    occupied cells, minus the UAV's own planned cells (a fence over them would be
    breached by the mission itself).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    gf = scenario.geofence
    written: list[Path] = []
    for uav_id in sorted(paths):
        path = paths[uav_id]
        build = build_mission(scenario, uav_id, path, autopilot)
        fence: list[MissionItem] = []
        if gf.enabled:
            fence = build_fence(scenario, known_occupied, n1_ring=gf.n1_ring,
                                inclusion=gf.inclusion, keep_clear=path)
        speed = scenario.uav(uav_id).speed_mps
        for label, items, mtype in (("mission", build.items, MISSION_TYPE_MISSION),
                                    ("fence", fence, MISSION_TYPE_FENCE)):
            for prob in check(items, autopilot, mission_type=mtype):
                log.warning("uav%d %s %s", uav_id, label, prob)
        data = make_plan(build.items, build.home, autopilot, fence, (), speed, speed)
        plan_p = out_dir / f"uav{uav_id}.plan"
        wpl_p = out_dir / f"uav{uav_id}.waypoints"
        write_plan(plan_p, data)
        write_wpl(wpl_p, build.items, build.home, autopilot)
        written += [plan_p, wpl_p]
        if fence:
            fence_p = out_dir / f"uav{uav_id}.fence.waypoints"
            write_wpl(fence_p, fence, build.home, autopilot)
            written.append(fence_p)
    return written


# --------------------------------------------------------------------------- argparse

def register(sub: Any) -> None:
    p = sub.add_parser("convert", help="convert a mission between .plan and .waypoints, "
                                       "or to a .geojson / .kml map",
                       description="Convert a mission file between QGroundControl .plan and "
                                   "QGC WPL 110 (.waypoints), chosen by extension. A plan's "
                                   "fence goes to OUT's .fence.waypoints sibling. OUT .geojson "
                                   "(RFC 7946) or .kml (KML 2.2) draws the mission items, the "
                                   "flight line, the fence and home for GIS tools.")
    p.add_argument("input", metavar="IN", help="input file (.plan or .waypoints)")
    p.add_argument("output", metavar="OUT",
                   help="output file (.plan, .waypoints, .geojson or .kml)")
    p.add_argument("--autopilot", choices=AUTOPILOTS, default=None,
                   help="mission flavour (default: the .plan's firmwareType, px4 for WPL)")
    p.set_defaults(func=_cmd_convert)

    c = sub.add_parser(
        "check", help="validate a mission file for an autopilot",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="List every defect of a mission file once, as 'item N: ...'; exit code "
                    "2 if there is any.\n\n"
                    "Item numbers are the file's own:\n"
                    "  .waypoints (QGC WPL 110): N is the row index, 0 for the home row\n"
                    "      right after the header (the line number is shown too);\n"
                    "  .plan: N is the position in mission.items (0 = first item);\n"
                    "      'plannedHomePosition' for the home; fence and rally items are\n"
                    "      numbered as uploaded, with the JSON path they come from.\n"
                    "Values the reader cannot accept (out of range, not a number, wrong\n"
                    "column count) are defects of their item; the rest is still checked.\n"
                    "Only a file that cannot be read at all (not text, no WPL header,\n"
                    "not a .plan JSON document) is a single error line.")
    c.add_argument("file", metavar="FILE", help="mission file (.plan or .waypoints)")
    c.add_argument("--autopilot", choices=AUTOPILOTS, default=None,
                   help="rules to check against (default: the .plan's firmwareType; "
                        "ardupilot for WPL, the ArduPilot / Mission Planner format)")
    c.set_defaults(func=_cmd_check)

