"""`mavplan convert` and `mavplan check`, plus the per-UAV mission files of `mavplan plan`.

File kinds are chosen by extension: `.plan` (QGroundControl JSON) or `.waypoints` /
`.txt` (QGC WPL 110). docs/missions.md describes formats and rules.
"""

from __future__ import annotations

import argparse
import logging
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
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
)
from mission_planner.plan_file import PlanData, make_plan, read_plan, write_plan
from mission_planner.scenario import Cell, Scenario
from mission_planner.wpl_file import read_wpl, write_wpl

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

def check_file(path: Path, autopilot: str | None = None) -> tuple[PlanData, list[str]]:
    """Problems of every list in a file, as the lines `mavplan check` prints."""
    data = load_mission_file(path, autopilot)
    ap = autopilot or data.autopilot
    lines: list[str] = []
    for label, items, mtype in (("", data.mission, MISSION_TYPE_MISSION),
                                ("fence ", data.fence, MISSION_TYPE_FENCE),
                                ("rally ", data.rally, MISSION_TYPE_RALLY)):
        probs: list[Problem] = check(items, ap, mission_type=mtype)
        lines += [f"{label}{p}" for p in probs]
    return data, lines


def _cmd_check(args: argparse.Namespace) -> int:
    path = Path(args.file)
    data, lines = check_file(path, args.autopilot)
    ap = args.autopilot or data.autopilot
    for line in lines:
        print(line)
    if lines:
        print(f"{path}: {len(lines)} problem(s) for {ap}")
        return 2
    print(f"OK: {path}: {len(data.mission)} mission item(s), {len(data.fence)} fence item(s), "
          f"{len(data.rally)} rally point(s), valid for {ap}")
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

    c = sub.add_parser("check", help="validate a mission file for an autopilot",
                       description="List every problem of a mission file as 'item N: ...'; "
                                   "exit code 2 if there is any.")
    c.add_argument("file", metavar="FILE", help="mission file (.plan or .waypoints)")
    c.add_argument("--autopilot", choices=AUTOPILOTS, default=None,
                   help="flavour to check against (default: the .plan's firmwareType, "
                        "px4 for WPL)")
    c.set_defaults(func=_cmd_check)

