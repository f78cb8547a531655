"""QGroundControl .plan files (JSON), docs/missions.md#plan-qgroundcontrol-json.

Writing: fileType "Plan", version 1, mission v2 with SimpleItems only (7 params each,
NaN written as null), geoFence v2 and rallyPoints v2 always present,
plannedHomePosition = the UAV's start. For ArduPilot (firmwareType 3) the mission's seq-0
home placeholder is not an entry of items[]: it is plannedHomePosition, as in QGC
(docs/missions.md#home). Output is deterministic (sorted keys, 4-space indent, repr floats), so
write -> read -> write is bit-exact.

Reading: SimpleItems become MISSION_ITEM_INT values exactly as MAVSDK's importer makes
them: x/y = round(deg * 1e7), floats rounded to float32, seq from 0, current = 1 on the
first item of each list, fence vertices in frame 0 with autocontinue 0, rally points in
frame 3. DO_JUMP's param1 is a doJumpId in the file and a seq in the items. For
ArduPilot files the home placeholder is rebuilt from plannedHomePosition (frame 0; MAVSDK
uses the superseded frame 5). ComplexItems (survey, corridor and structure scans) are
refused: MissionFileError names the file, the item index and its complexItemType.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mission_planner.errors import MissionFileError
from mission_planner.mission_items import (
    CIRCLE_COMMANDS,
    CMD_DO_JUMP,
    CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    CMD_NAV_FENCE_CIRCLE_INCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    CMD_NAV_FENCE_RETURN_POINT,
    CMD_NAV_RALLY_POINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    GLOBAL_FRAMES,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_TYPE_QUADROTOR,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    POLYGON_COMMANDS,
    MissionItem,
    deg_to_e7,
    f32,
    fence_groups,
    home_item,
    renumber,
)

ALT_MODE_RELATIVE = 1
ALT_MODE_ABSOLUTE = 2
ALT_MODE_TERRAIN = 4


@dataclass(frozen=True)
class PlanData:
    """What a .plan holds, as MISSION_ITEM_INT lists plus the plan-level metadata."""

    mission: list[MissionItem]
    fence: list[MissionItem]
    rally: list[MissionItem]
    home: tuple[float, float, float]
    firmware_type: int = MAV_AUTOPILOT_PX4
    vehicle_type: int = MAV_TYPE_QUADROTOR
    cruise_speed: float = 15.0
    hover_speed: float = 5.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def autopilot(self) -> str:
        return "ardupilot" if self.firmware_type == MAV_AUTOPILOT_ARDUPILOTMEGA else "px4"


# --------------------------------------------------------------------------- writing

def _num(v: float) -> float | int | None:
    """JSON value for a float: null for NaN, int when integral (as QGC writes)."""
    if math.isnan(v):
        return None
    if math.isinf(v):
        raise ValueError(f"cannot write an infinite value ({v}) into a .plan")
    if v == int(v) and abs(v) < 2**53:
        return int(v)
    return v


def _deg(e7: int) -> float | int:
    v = e7 / 1e7
    return int(v) if v == int(v) else v


# x/y are degE7 (params 5/6 are degrees in a .plan)
GLOBAL_FRAMES_ALL = GLOBAL_FRAMES | {FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT}


def _is_positional(it: MissionItem) -> bool:
    return it.frame in GLOBAL_FRAMES_ALL


def _simple_item(it: MissionItem, jump_id: int, seq_to_jump: dict[int, int]) -> dict[str, Any]:
    p1 = it.param1
    if it.command == CMD_DO_JUMP and int(p1) in seq_to_jump:
        p1 = float(seq_to_jump[int(p1)])
    params = [_num(p1), _num(it.param2), _num(it.param3), _num(it.param4)]
    d: dict[str, Any] = {"type": "SimpleItem", "command": it.command, "frame": it.frame,
                         "autoContinue": bool(it.autocontinue), "doJumpId": jump_id}
    if _is_positional(it):
        params += [_deg(it.x), _deg(it.y), _num(it.z)]
        mode = {3: ALT_MODE_RELATIVE, 6: ALT_MODE_RELATIVE, 10: ALT_MODE_TERRAIN,
                11: ALT_MODE_TERRAIN}.get(it.frame, ALT_MODE_ABSOLUTE)
        d.update({"AMSLAltAboveTerrain": None, "Altitude": _num(it.z), "AltitudeMode": mode})
    else:
        params += [_num(float(it.x)), _num(float(it.y)), _num(it.z)]
    d["params"] = params
    return d


def _fence_json(fence: Sequence[MissionItem], src: str) -> dict[str, Any]:
    polygons: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []
    out: dict[str, Any] = {"version": 2, "polygons": polygons, "circles": circles}
    for group in fence_groups(fence, src):
        it = group[0]
        if it.command in POLYGON_COMMANDS:
            polygons.append({"inclusion": it.command == CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                             "polygon": [[_deg(g.x), _deg(g.y)] for g in group],
                             "version": 1})
        elif it.command in CIRCLE_COMMANDS:
            circles.append({"inclusion": it.command == CMD_NAV_FENCE_CIRCLE_INCLUSION,
                            "circle": {"center": [_deg(it.x), _deg(it.y)],
                                       "radius": _num(it.param1)},
                            "version": 1})
        else:
            out["breachReturn"] = [_deg(it.x), _deg(it.y), _num(it.z)]
    return out


def plan_to_json(data: PlanData, src: str = "<plan>") -> str:
    """The .plan text for `data` (deterministic)."""
    mission = list(data.mission)
    offset = 0
    if data.firmware_type == MAV_AUTOPILOT_ARDUPILOTMEGA and mission:
        mission = mission[1:]  # seq-0 home placeholder lives in plannedHomePosition
        offset = 1
    seq_to_jump = {i + offset: i + 1 for i in range(len(mission))}
    items = []
    for i, it in enumerate(mission):
        try:
            items.append(_simple_item(it, i + 1, seq_to_jump))
        except ValueError as exc:
            raise MissionFileError(f"{src}: item {i + offset}: {exc}") from None
    try:
        home = [_num(v) for v in data.home]
        rally = [[_deg(r.x), _deg(r.y), _num(r.z)] for r in data.rally]
        fence = _fence_json(data.fence, src)
    except ValueError as exc:
        raise MissionFileError(f"{src}: {exc}") from None
    doc: dict[str, Any] = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": data.firmware_type,
            "vehicleType": data.vehicle_type,
            "cruiseSpeed": _num(data.cruise_speed),
            "hoverSpeed": _num(data.hover_speed),
            "globalPlanAltitudeMode": ALT_MODE_RELATIVE,
            "plannedHomePosition": home,
            "items": items,
        },
        "geoFence": fence,
        "rallyPoints": {"version": 2, "points": rally},
    }
    return json.dumps(doc, indent=4, sort_keys=True, allow_nan=False) + "\n"


def atomic_write_text(path: Path, text: str) -> None:
    """Write via a temp file in the same directory and os.replace: never half a file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_plan(path: Path | str, data: PlanData) -> None:
    """Write `data` as a QGroundControl `.plan`, atomically (docs/missions.md).

    Parameters
    ----------
    path : Path or str
        Where; replaced whole or not at all.
    data : PlanData
        From `make_plan` or `read_plan`.

    Raises
    ------
    MissionFileError
        An item cannot be represented in the format.
    """
    atomic_write_text(Path(path), plan_to_json(data, str(path)))


def make_plan(mission: Sequence[MissionItem], home: tuple[float, float, float],
              autopilot: str = "px4", fence: Sequence[MissionItem] = (),
              rally: Sequence[MissionItem] = (), cruise_speed: float = 15.0,
              hover_speed: float = 5.0) -> PlanData:
    fw = MAV_AUTOPILOT_ARDUPILOTMEGA if autopilot == "ardupilot" else MAV_AUTOPILOT_PX4
    return PlanData(mission=list(mission), fence=list(fence), rally=list(rally),
                    home=(float(home[0]), float(home[1]), float(home[2])), firmware_type=fw,
                    cruise_speed=cruise_speed, hover_speed=hover_speed)


# --------------------------------------------------------------------------- reading

@dataclass(frozen=True)
class ReadDefect:
    """A value `scan_plan` could not accept: `where` is its JSON path; `index` the position
    in `lst` ("mission", "fence", "rally" or "plan") of the item it belongs to; `field` the
    MISSION_ITEM_INT field it would have filled ("*" for the whole item)."""

    lst: str
    index: int
    field: str
    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}"


class _FieldError(MissionFileError):
    def __init__(self, src: str, where: str, msg: str) -> None:
        super().__init__(f"{src}: {where}: {msg}")
        self.where = where
        self.msg = msg


class _Ctx:
    """Reading context: strict (raise at the first bad value) or lenient (record it)."""

    def __init__(self, src: str, lenient: bool = False) -> None:
        self.src = src
        self.lenient = lenient
        self.defects: list[ReadDefect] = []

    def fail(self, where: str, msg: str) -> MissionFileError:
        return _FieldError(self.src, where, msg)

    def soft(self, exc: MissionFileError, lst: str, index: int, field: str) -> None:
        """Record `exc` against an item in lenient mode; re-raise it in strict mode."""
        if not self.lenient or not isinstance(exc, _FieldError):
            raise exc
        self.defects.append(ReadDefect(lst, index, field, exc.where, exc.msg))

    def obj(self, parent: dict[str, Any], key: str, where: str) -> dict[str, Any]:
        v = parent.get(key)
        if not isinstance(v, dict):
            raise self.fail(f"{where}{key}", "missing or not an object")
        return v

    def num(self, v: Any, where: str, allow_null: bool = False) -> float:
        if v is None and allow_null:
            return math.nan
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(where, f"must be a number, got {_short(v)}")
        return float(v)

    def int_(self, v: Any, where: str) -> int:
        if (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                or v != int(v)):
            raise self.fail(where, f"must be an integer, got {_short(v)}")
        if not -2**31 <= v < 2**31:
            raise self.fail(where, f"out of range: {_short(v)}")
        return int(v)

    def version(self, d: dict[str, Any], want: int, where: str) -> None:
        if d.get("version") != want:
            raise self.fail(f"{where}version", f"must be {want}, got {_short(d.get('version'))}")

    def latlon(self, v: Any, where: str, n: int = 2) -> list[float]:
        if not isinstance(v, list) or len(v) != n:
            raise self.fail(where, f"must be a list of {n} numbers, got {_short(v)}")
        vals = [self.num(x, f"{where}[{i}]") for i, x in enumerate(v)]
        if not (-90.0 <= vals[0] <= 90.0 and -180.0 <= vals[1] <= 180.0):
            raise self.fail(where, f"latitude/longitude out of range: {_short(v)}")
        return vals


def _short(v: Any) -> str:
    """repr of a JSON value, cut so that one defect stays one line."""
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


_PARAM_FIELDS = ("param1", "param2", "param3", "param4", "x", "y", "z")


def _item_from_simple(ctx: _Ctx, d: dict[str, Any], where: str,
                      pos: int = 0) -> tuple[MissionItem, int]:
    """One SimpleItem; in lenient mode a bad value is recorded against item `pos`."""

    def get(field: str, default: Any, read: Any) -> Any:
        try:
            return read()
        except MissionFileError as exc:
            ctx.soft(exc, "mission", pos, field)
            return default

    command = get("command", 0, lambda: ctx.int_(d.get("command"), f"{where}.command"))
    frame = get("frame", FRAME_GLOBAL_RELATIVE_ALT,
                lambda: ctx.int_(d.get("frame"), f"{where}.frame"))
    params = d.get("params")
    if not isinstance(params, list) or len(params) != 7:
        ctx.soft(ctx.fail(f"{where}.params", f"must be a list of 7 numbers, got "
                                             f"{_short(params)}"), "mission", pos, "*")
        params = [0.0] * 7
    p = [get(_PARAM_FIELDS[i], 0.0,
             lambda i=i, v=v: ctx.num(v, f"{where}.params[{i}]", allow_null=True))
         for i, v in enumerate(params)]
    ac = d.get("autoContinue", True)
    if not isinstance(ac, bool):
        ctx.soft(ctx.fail(f"{where}.autoContinue", f"must be true or false, got {_short(ac)}"),
                 "mission", pos, "autocontinue")
        ac = True
    jump_id = d.get("doJumpId", 0)
    jump_id = get("*", 0, lambda: ctx.int_(jump_id, f"{where}.doJumpId")) \
        if jump_id is not None else 0
    global_frame = frame in GLOBAL_FRAMES_ALL
    xy: list[int] = []
    for k, name in ((4, "latitude"), (5, "longitude")):
        v = p[k]
        if math.isnan(v):
            xy.append(0)
            continue
        e7 = deg_to_e7(v) if global_frame else int(round(v))
        if not -2**31 <= e7 < 2**31:
            ctx.soft(ctx.fail(f"{where}.params[{k}]", f"{name} out of range: {v!r}"),
                     "mission", pos, _PARAM_FIELDS[k])
            e7 = 0
        xy.append(e7)
    x, y = xy
    item = MissionItem(seq=0, frame=frame, command=command, current=0, autocontinue=int(ac),
                       param1=f32(p[0]), param2=f32(p[1]), param3=f32(p[2]), param4=f32(p[3]),
                       x=x, y=y, z=f32(p[6]), mission_type=MISSION_TYPE_MISSION)
    return item, jump_id


def _fence_items(ctx: _Ctx, gf: dict[str, Any]) -> tuple[list[MissionItem], list[str]]:
    """The fence list and, per item, the JSON path it came from."""
    items: list[MissionItem] = []
    wheres: list[str] = []

    def add(where: str, cmd: int, lat: float, lon: float, p1: float, z: float = 0.0,
            frame: int = FRAME_GLOBAL) -> None:
        items.append(MissionItem(seq=0, frame=frame, command=cmd, current=0, autocontinue=0,
                                 param1=f32(p1), param2=0.0, param3=0.0, param4=0.0,
                                 x=deg_to_e7(lat), y=deg_to_e7(lon), z=f32(z),
                                 mission_type=MISSION_TYPE_FENCE))
        wheres.append(where)

    def point(v: Any, where: str, n: int = 2) -> tuple[list[float], str]:
        """lat, lon (, alt) of a vertex; a bad one is recorded and read as 0."""
        try:
            return ctx.latlon(v, where, n), ""
        except MissionFileError as exc:
            ctx.soft(exc, "fence", len(items), "position")
            return [0.0] * n, "position"

    polys = gf.get("polygons", [])
    if not isinstance(polys, list):
        ctx.soft(ctx.fail("geoFence.polygons", "must be a list"), "fence", len(items), "*")
        polys = []
    for i, poly in enumerate(polys):
        w = f"geoFence.polygons[{i}]"
        pts = poly.get("polygon") if isinstance(poly, dict) else None
        if not isinstance(pts, list) or len(pts) < 3:
            ctx.soft(ctx.fail(f"{w}.polygon", "must list at least 3 [lat, lon] vertices"),
                     "fence", len(items), "*")
            continue
        inc = poly.get("inclusion", True) if isinstance(poly, dict) else True
        cmd = (CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if inc
               else CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        for j, pt in enumerate(pts):
            (lat, lon), _ = point(pt, f"{w}.polygon[{j}]")
            add(f"{w}.polygon[{j}]", cmd, lat, lon, float(len(pts)))
    circles = gf.get("circles", [])
    if not isinstance(circles, list):
        ctx.soft(ctx.fail("geoFence.circles", "must be a list"), "fence", len(items), "*")
        circles = []
    for i, c in enumerate(circles):
        w = f"geoFence.circles[{i}]"
        circ = c.get("circle") if isinstance(c, dict) else None
        if not isinstance(circ, dict):
            ctx.soft(ctx.fail(f"{w}.circle", "missing or not an object"), "fence", len(items),
                     "*")
            continue
        (lat, lon), _ = point(circ.get("center"), f"{w}.circle.center")
        try:
            radius = ctx.num(circ.get("radius"), f"{w}.circle.radius")
        except MissionFileError as exc:
            ctx.soft(exc, "fence", len(items), "param1")
            radius = 1.0
        cmd = CMD_NAV_FENCE_CIRCLE_INCLUSION if c.get("inclusion", True) \
            else CMD_NAV_FENCE_CIRCLE_EXCLUSION
        add(w, cmd, lat, lon, radius)
    if "breachReturn" in gf:
        (lat, lon, alt), _ = point(gf["breachReturn"], "geoFence.breachReturn", 3)
        add("geoFence.breachReturn", CMD_NAV_FENCE_RETURN_POINT, lat, lon, 0.0, alt,
            FRAME_GLOBAL_RELATIVE_ALT)
    return items, wheres


@dataclass(frozen=True)
class PlanScan:
    """A .plan read without stopping at bad values: the lists as far as they could be
    read, the values that could not (`defects`), and the JSON path of each fence and rally
    item (their numbering in the file)."""

    data: PlanData
    defects: list[ReadDefect]
    fence_where: list[str]
    rally_where: list[str]


def _read(text: str, src: str, autopilot: str | None, lenient: bool) -> PlanScan:
    ctx = _Ctx(src, lenient)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{src}: line {exc.lineno} column {exc.colno}: "
                               f"not valid JSON: {exc.msg}") from None
    except RecursionError:
        raise MissionFileError(f"{src}: not a .plan: JSON nested too deeply") from None
    if not isinstance(doc, dict):
        raise ctx.fail("top level", "must be a JSON object")
    if doc.get("fileType") != "Plan":
        raise ctx.fail("fileType", f"must be \"Plan\", got {_short(doc.get('fileType'))}")
    ctx.version(doc, 1, "")
    mission = ctx.obj(doc, "mission", "")
    ctx.version(mission, 2, "mission.")

    def plan_value(read: Any, default: Any) -> Any:
        try:
            return read()
        except MissionFileError as exc:
            ctx.soft(exc, "plan", 0, "*")
            return default

    fw = plan_value(lambda: ctx.int_(mission.get("firmwareType", MAV_AUTOPILOT_PX4),
                                     "mission.firmwareType"), MAV_AUTOPILOT_PX4)
    if autopilot is not None:
        fw = MAV_AUTOPILOT_ARDUPILOTMEGA if autopilot == "ardupilot" else MAV_AUTOPILOT_PX4
    home_raw = mission.get("plannedHomePosition")
    try:
        if not isinstance(home_raw, list) or len(home_raw) != 3:
            raise ctx.fail("mission.plannedHomePosition", "must be [lat, lon, alt]")
        hl = ctx.latlon(home_raw, "mission.plannedHomePosition", 3)
    except MissionFileError as exc:
        ctx.soft(exc, "home", 0, "position")
        hl = [0.0, 0.0, 0.0]
    home = (hl[0], hl[1], hl[2])

    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise ctx.fail("mission.items", "missing or not a list")
    items: list[MissionItem] = []
    jump_ids: list[int] = []
    for i, d in enumerate(raw_items):
        where = f"mission.items[{i}]"
        kind = d.get("type") if isinstance(d, dict) else None
        if isinstance(d, dict) and kind == "SimpleItem":
            item, jid = _item_from_simple(ctx, d, where, i)
            items.append(item)
            jump_ids.append(jid)
            continue
        if kind == "ComplexItem":
            name = _short(d.get("complexItemType", "unknown"))
            msg = (f"ComplexItem {name} is not supported; only SimpleItems can be read "
                   f"(convert it to waypoints in QGroundControl first)")
            if not lenient:
                raise MissionFileError(f"{src}: {where} (item {i}): {msg}")
            ctx.defects.append(ReadDefect("mission", i, "*", where, msg))
        elif not isinstance(d, dict):
            ctx.soft(ctx.fail(where, "must be an object"), "mission", i, "*")
        else:
            ctx.soft(ctx.fail(f"{where}.type", f"must be \"SimpleItem\", got {_short(kind)}"),
                     "mission", i, "*")
        items.append(MissionItem(seq=0, frame=FRAME_GLOBAL_RELATIVE_ALT, command=0, current=0,
                                 autocontinue=1, param1=0.0, param2=0.0, param3=0.0,
                                 param4=0.0, x=0, y=0, z=0.0))
        jump_ids.append(0)

    offset = 0
    if fw == MAV_AUTOPILOT_ARDUPILOTMEGA:
        items.insert(0, home_item(home))
        offset = 1
    jump_to_seq = {jid: i + offset for i, jid in enumerate(jump_ids) if jid}
    fixed: list[MissionItem] = []
    for i, it in enumerate(items):
        if it.command == CMD_DO_JUMP and math.isfinite(it.param1):
            jid = int(it.param1)
            if jid in jump_to_seq:
                it = replace(it, param1=float(jump_to_seq[jid]))
            else:
                ctx.soft(ctx.fail(f"mission.items[{i - offset}].params[0]",
                                  f"DO_JUMP target doJumpId {jid} does not exist"),
                         "mission", i - offset, "param1")
        fixed.append(it)

    try:
        gf = ctx.obj(doc, "geoFence", "")
        ctx.version(gf, 2, "geoFence.")
    except MissionFileError as exc:
        ctx.soft(exc, "plan", 0, "*")
        gf = {}
    fence, fence_where = _fence_items(ctx, gf)
    rally, rally_where = _rally_items(ctx, doc)
    data = PlanData(
        mission=renumber(fixed, 0) if fixed else [],
        fence=renumber(fence, 0),
        rally=renumber(rally, 0),
        home=home,
        firmware_type=fw,
        vehicle_type=plan_value(lambda: ctx.int_(mission.get("vehicleType", MAV_TYPE_QUADROTOR),
                                                 "mission.vehicleType"), MAV_TYPE_QUADROTOR),
        cruise_speed=plan_value(lambda: ctx.num(mission.get("cruiseSpeed", 15.0),
                                                "mission.cruiseSpeed"), 15.0),
        hover_speed=plan_value(lambda: ctx.num(mission.get("hoverSpeed", 5.0),
                                               "mission.hoverSpeed"), 5.0),
    )
    return PlanScan(data, ctx.defects, fence_where, rally_where)


def _rally_items(ctx: _Ctx, doc: dict[str, Any]) -> tuple[list[MissionItem], list[str]]:
    rally: list[MissionItem] = []
    wheres: list[str] = []
    try:
        rp = ctx.obj(doc, "rallyPoints", "")
        ctx.version(rp, 2, "rallyPoints.")
        pts = rp.get("points", [])
        if not isinstance(pts, list):
            raise ctx.fail("rallyPoints.points", "must be a list")
    except MissionFileError as exc:
        ctx.soft(exc, "plan", 0, "*")
        pts = []
    for i, pt in enumerate(pts):
        where = f"rallyPoints.points[{i}]"
        try:
            lat, lon, alt = ctx.latlon(pt, where, 3)
        except MissionFileError as exc:
            ctx.soft(exc, "rally", len(rally), "position")
            lat = lon = alt = 0.0
        rally.append(MissionItem(seq=0, frame=FRAME_GLOBAL_RELATIVE_ALT,
                                 command=CMD_NAV_RALLY_POINT, current=0, autocontinue=0,
                                 param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                                 x=deg_to_e7(lat), y=deg_to_e7(lon), z=f32(alt),
                                 mission_type=MISSION_TYPE_RALLY))
        wheres.append(where)
    return rally, wheres


def parse_plan(text: str, src: str = "<plan>", autopilot: str | None = None) -> PlanData:
    """Parse .plan text; `autopilot` overrides the file's firmwareType for the home item.

    Raises
    ------
    MissionFileError : at the first value that cannot be used, naming its JSON path.
    """
    return _read(text, src, autopilot, lenient=False).data


def scan_plan(text: str, src: str = "<plan>", autopilot: str | None = None) -> PlanScan:
    """Read .plan text without stopping at bad values (`mavplan check` lists them all).

    Raises
    ------
    MissionFileError : only when the text is not a .plan at all (not JSON, no
        fileType "Plan", no mission object or items list, wrong versions).
    """
    return _read(text, src, autopilot, lenient=True)


def read_text(path: Path | str) -> str:
    """A mission file's text; MissionFileError if it is missing or not UTF-8 text."""
    p = Path(path)
    try:
        return p.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{p}: cannot read: {exc}") from None


def read_plan(path: Path | str, autopilot: str | None = None) -> PlanData:
    """Read a .plan file (ours or QGroundControl's).

    Parameters
    ----------
    path : Path or str
        The `.plan` (JSON) file.
    autopilot : {"px4", "ardupilot"}, optional
        The flavour to read it as; default: the file's firmwareType.

    Returns
    -------
    PlanData
        The mission, fence and rally items, the home position and the plan metadata.

    Raises
    ------
    MissionFileError
        The file cannot be read, or a field is wrong (the message names it).
    """
    return parse_plan(read_text(path), str(path), autopilot)
