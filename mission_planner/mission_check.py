"""Static checks of a MISSION_ITEM_INT list for one autopilot flavour (`mavplan check`).

Each defect is reported once, with the item number (seq position) it is at. Rules:
- numbering: item i must have seq i; mission_type must be the list's type;
- current: exactly one item has current=1 (MAVSDK refuses anything else,
  docs/protocol.md#sequences);
  items other than 0/1 in current or autocontinue are reported;
- ranges: lat in [-90, 90], lon in [-180, 180] for global frames; lat = lon = 0 on a
  positional item ("current position" for ArduPilot, docs/missions.md#ardupilot-as-a-target); NaN
  anywhere but
  param4 (docs/missions.md#ardupilot-as-a-target), and for ArduPilot param4 NaN only on the
  commands whose yaw it
  means (16, 21, 22, 84, 85: AP_Mission::sanity_check_params); infinity anywhere;
- frames (docs/missions.md#frames): PX4 takes positional commands in frames 0/3/5/6 and the other
  commands only in frame 2; ArduPilot takes positional commands in 0/3/5/6/10/11
  (terrain frames need terrain data; docs/missions.md#ardupilot-as-a-target) and ignores the frame
  of other
  commands. (AP_Mission also takes frame 2 on a positional command, as AMSL: we report it,
  since a mission written in frame 2 almost never means sea-level altitudes);
- commands: those PX4's mavlink_mission.cpp parses (its two accepted lists), or those
  ArduPilot's AP_Mission stores (the common subset listed below); fence and rally
  commands only in fence and rally lists;
- capacity: PX4 missions 1000 items (CONFIG_NUM_MISSION_ITMES_SUPPORTED default), fences
  64 (DM_KEY_FENCE_POINTS_MAX), rally 32 (DM_KEY_SAFE_POINTS_MAX); ArduPilot missions 650
  including home (observed in SITL, docs/missions.md#ardupilot-as-a-target); ArduPilot fence/rally
  capacity is
  not known from our sources and is not checked;
- ArduPilot: seq 1 must be NAV_TAKEOFF when the mission starts on the ground
  (docs/missions.md#ardupilot-as-a-target), i.e. unless the caller says it is an in-flight
  replacement;
- fences: polygon vertex count (param1) >= 3, the same on every vertex of the polygon,
  and equal to the number of consecutive vertices of that polygon; circle radius > 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mission_planner import mav_cmd as C
from mission_planner.mission_items import (
    CIRCLE_COMMANDS,
    CMD_NAV_RALLY_POINT,
    CMD_NAV_TAKEOFF,
    FENCE_COMMANDS,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    POLYGON_COMMANDS,
    MissionItem,
)

# PX4 mavlink_mission.cpp, parse_mavlink_mission_item(): commands with a position
PX4_POSITIONAL = frozenset({
    C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TIME,
    C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_NAV_LOITER_TO_ALT, C.MAV_CMD_NAV_ROI,
    C.MAV_CMD_NAV_VTOL_TAKEOFF, C.MAV_CMD_NAV_VTOL_LAND, C.MAV_CMD_DO_SET_ROI_LOCATION,
    C.MAV_CMD_DO_SET_ROI, C.MAV_CMD_COMPONENT_ARM_DISARM, C.MAV_CMD_DO_AUTOTUNE_ENABLE,
    C.MAV_CMD_CONDITION_GATE, C.MAV_CMD_NAV_FENCE_RETURN_POINT,
    C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    C.MAV_CMD_NAV_RALLY_POINT,
})
# ... and commands accepted only in MAV_FRAME_MISSION
PX4_MISSION_FRAME = frozenset({
    C.MAV_CMD_NAV_RETURN_TO_LAUNCH, C.MAV_CMD_NAV_ROI, C.MAV_CMD_NAV_DELAY,
    C.MAV_CMD_CONDITION_DELAY, C.MAV_CMD_CONDITION_DISTANCE, C.MAV_CMD_DO_JUMP,
    C.MAV_CMD_DO_CHANGE_SPEED, C.MAV_CMD_DO_SET_HOME, C.MAV_CMD_DO_SET_ACTUATOR,
    C.MAV_CMD_DO_LAND_START, C.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, C.MAV_CMD_DO_SET_ROI_NONE,
    C.MAV_CMD_DO_CONTROL_VIDEO, C.MAV_CMD_DO_SET_ROI, C.MAV_CMD_DO_DIGICAM_CONTROL,
    C.MAV_CMD_DO_MOUNT_CONFIGURE, C.MAV_CMD_DO_MOUNT_CONTROL, C.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    C.MAV_CMD_DO_GRIPPER, C.MAV_CMD_DO_AUTOTUNE_ENABLE, C.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
    C.MAV_CMD_OBLIQUE_SURVEY, C.MAV_CMD_COMPONENT_ARM_DISARM, C.MAV_CMD_SET_CAMERA_MODE,
    C.MAV_CMD_SET_CAMERA_FOCUS, C.MAV_CMD_SET_CAMERA_SOURCE, C.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    C.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, C.MAV_CMD_IMAGE_START_CAPTURE,
    C.MAV_CMD_IMAGE_STOP_CAPTURE, C.MAV_CMD_DO_TRIGGER_CONTROL, C.MAV_CMD_VIDEO_START_CAPTURE,
    C.MAV_CMD_VIDEO_STOP_CAPTURE, C.MAV_CMD_DO_VTOL_TRANSITION, C.MAV_CMD_DO_WINCH,
})
# ArduPilot AP_Mission::mavlink_int_to_mission_cmd(): NAV commands with a location ...
ARDU_POSITIONAL = frozenset({
    C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TURNS,
    C.MAV_CMD_NAV_LOITER_TIME, C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF,
    C.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT, C.MAV_CMD_NAV_LOITER_TO_ALT,
    C.MAV_CMD_NAV_SPLINE_WAYPOINT, C.MAV_CMD_NAV_VTOL_TAKEOFF, C.MAV_CMD_NAV_VTOL_LAND,
    C.MAV_CMD_NAV_PAYLOAD_PLACE, C.MAV_CMD_NAV_FENCE_RETURN_POINT,
    C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    C.MAV_CMD_NAV_RALLY_POINT,
})
# ... and the other commands it stores (their frame is not looked at)
ARDU_OTHER = frozenset({
    C.MAV_CMD_NAV_RETURN_TO_LAUNCH, C.MAV_CMD_NAV_ALTITUDE_WAIT, C.MAV_CMD_NAV_GUIDED_ENABLE,
    C.MAV_CMD_NAV_DELAY, C.MAV_CMD_CONDITION_DELAY, C.MAV_CMD_CONDITION_DISTANCE,
    C.MAV_CMD_CONDITION_YAW, C.MAV_CMD_DO_SET_MODE, C.MAV_CMD_DO_JUMP, C.MAV_CMD_DO_CHANGE_SPEED,
    C.MAV_CMD_DO_SET_HOME, C.MAV_CMD_DO_SET_RELAY, C.MAV_CMD_DO_REPEAT_RELAY,
    C.MAV_CMD_DO_SET_SERVO, C.MAV_CMD_DO_REPEAT_SERVO, C.MAV_CMD_DO_LAND_START,
    C.MAV_CMD_DO_GO_AROUND, C.MAV_CMD_DO_SET_REVERSE, C.MAV_CMD_DO_SET_ROI_LOCATION,
    C.MAV_CMD_DO_SET_ROI_NONE, C.MAV_CMD_DO_SET_ROI_SYSID, C.MAV_CMD_DO_SET_ROI,
    C.MAV_CMD_DO_DIGICAM_CONFIGURE, C.MAV_CMD_DO_DIGICAM_CONTROL, C.MAV_CMD_DO_MOUNT_CONTROL,
    C.MAV_CMD_DO_SET_CAM_TRIGG_DIST, C.MAV_CMD_DO_FENCE_ENABLE, C.MAV_CMD_DO_PARACHUTE,
    C.MAV_CMD_DO_INVERTED_FLIGHT, C.MAV_CMD_DO_GRIPPER, C.MAV_CMD_DO_AUTOTUNE_ENABLE,
    C.MAV_CMD_NAV_SET_YAW_SPEED, C.MAV_CMD_DO_SET_RESUME_REPEAT_DIST, C.MAV_CMD_DO_GUIDED_LIMITS,
    C.MAV_CMD_DO_ENGINE_CONTROL, C.MAV_CMD_SET_CAMERA_ZOOM, C.MAV_CMD_SET_CAMERA_FOCUS,
    C.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, C.MAV_CMD_IMAGE_START_CAPTURE,
    C.MAV_CMD_IMAGE_STOP_CAPTURE, C.MAV_CMD_VIDEO_START_CAPTURE, C.MAV_CMD_VIDEO_STOP_CAPTURE,
    C.MAV_CMD_DO_VTOL_TRANSITION, C.MAV_CMD_DO_WINCH,
})
# AP_Mission::sanity_check_params(): the only params that may be NaN, per command
ARDU_NAN_OK = {
    C.MAV_CMD_NAV_WAYPOINT: {4}, C.MAV_CMD_NAV_LAND: {4}, C.MAV_CMD_NAV_TAKEOFF: {4},
    C.MAV_CMD_NAV_VTOL_TAKEOFF: {4}, C.MAV_CMD_NAV_VTOL_LAND: {3, 4},
}

CAPACITY = {
    ("px4", MISSION_TYPE_MISSION): 1000,
    ("px4", MISSION_TYPE_FENCE): 64,
    ("px4", MISSION_TYPE_RALLY): 32,
    ("ardupilot", MISSION_TYPE_MISSION): 650,
}
TYPE_NAMES = {MISSION_TYPE_MISSION: "mission", MISSION_TYPE_FENCE: "fence",
              MISSION_TYPE_RALLY: "rally"}


@dataclass(frozen=True)
class Problem:
    """One defect: `seq` is the item's position in the list; `field` the MISSION_ITEM_INT
    field it is about ("position" for x and y together, "count" for the list's length), so
    that a reader which could not read that field can drop the consequential problem."""

    seq: int
    message: str
    field: str = ""

    def __str__(self) -> str:
        return f"item {self.seq}: {self.message}"


def _positional(autopilot: str, command: int) -> bool:
    return command in (PX4_POSITIONAL if autopilot == "px4" else ARDU_POSITIONAL)


def check(items: Sequence[MissionItem], autopilot: str = "px4",
          mission_type: int | None = None, on_ground: bool = True,
          home_row: bool = False) -> list[Problem]:
    """All problems of `items` for `autopilot` ("px4" or "ardupilot"), in item order.

    Parameters
    ----------
    items : the list as uploaded (seq 0..N-1), or with `home_row` a WPL file's rows.
    autopilot : "px4" or "ardupilot".
    mission_type : defaults to the first item's.
    on_ground : False skips ArduPilot's takeoff-at-seq-1 rule (an in-flight replacement).
    home_row : items[0] is a WPL file's home row (row 0). It keeps its number; unless it is
        ArduPilot's own seq-0 home (an ArduPilot mission) it is not uploaded, so only its
        numbering, values and (for a mission) current flag are checked, and it does not
        count towards capacity.

    Returns
    -------
    The problems, sorted by item number.

    Raises
    ------
    ValueError : for an unknown autopilot.
    """
    if autopilot not in ("px4", "ardupilot"):
        raise ValueError(f"autopilot must be px4 or ardupilot, got {autopilot!r}")
    probs: list[Problem] = []
    if not items:
        return probs
    if mission_type is None:
        mission_type = items[1 if home_row and len(items) > 1 else 0].mission_type
    mtype = mission_type
    tname = TYPE_NAMES.get(mtype, str(mtype))
    # a home row that the autopilot does not receive as an item of this list
    extra = 1 if home_row and not (autopilot == "ardupilot"
                                    and mtype == MISSION_TYPE_MISSION) else 0

    cap = CAPACITY.get((autopilot, mtype))
    if cap is not None and len(items) - extra > cap:
        probs.append(Problem(cap + extra,
                             f"{len(items) - extra} {tname} items exceed the {autopilot} "
                             f"capacity of {cap} (items {cap + extra}..{len(items) - 1} "
                             f"do not fit)", "count"))

    counted = 1 if extra and mtype != MISSION_TYPE_MISSION else 0
    currents = [i for i, it in enumerate(items) if it.current == 1 and i >= counted]
    if not currents:
        probs.append(Problem(counted, "no item has current=1 (exactly one must)", "current"))
    for i in currents[1:]:
        probs.append(Problem(i, f"current=1 again (item {currents[0]} is already current; "
                                f"exactly one must be)", "current"))

    if autopilot == "ardupilot" and mtype == MISSION_TYPE_MISSION and on_ground:
        if len(items) < 2:
            probs.append(Problem(len(items), "ArduPilot needs NAV_TAKEOFF at seq 1 "
                                             "(seq 0 is home); the mission ends before it",
                                 "count"))
        elif items[1].command != CMD_NAV_TAKEOFF:
            probs.append(Problem(1, f"ArduPilot needs NAV_TAKEOFF (22) at seq 1, got command "
                                    f"{items[1].command}", "command"))

    for i, it in enumerate(items):
        probs += [Problem(i, m, f) for f, m in _item_problems(autopilot, mtype, tname, it, i,
                                                              is_home=extra == 1 and i == 0)]
    if mtype == MISSION_TYPE_FENCE:
        probs += _polygon_problems(items, extra)
    probs.sort(key=lambda p: p.seq)
    return probs


def _item_problems(autopilot: str, mtype: int, tname: str, it: MissionItem, i: int,
                   is_home: bool) -> list[tuple[str, str]]:
    """(field, message) for one item; a home row that is not uploaded skips the list rules."""
    msgs: list[tuple[str, str]] = []
    if it.seq != i:
        msgs.append(("seq", f"seq is {it.seq}, expected {i}"))
    if it.mission_type != mtype and not is_home:
        msgs.append(("mission_type", f"mission_type {it.mission_type} in a {tname} list "
                                     f"({mtype})"))
    if it.current not in (0, 1):
        msgs.append(("current", f"current must be 0 or 1, got {it.current}"))
    if it.autocontinue not in (0, 1):
        msgs.append(("autocontinue", f"autocontinue must be 0 or 1, got {it.autocontinue}"))
    floats = {"param1": it.param1, "param2": it.param2, "param3": it.param3,
              "param4": it.param4, "z": it.z}
    for name, v in floats.items():
        if math.isinf(v):
            msgs.append((name, f"{name} is infinite"))
        elif math.isnan(v) and name != "param4":
            msgs.append((name, f"{name} is NaN (only param4 may be NaN)"))
        elif (math.isnan(v) and autopilot == "ardupilot" and not is_home
              and it.command in ARDU_POSITIONAL | ARDU_OTHER
              and 4 not in ARDU_NAN_OK.get(it.command, set())):
            msgs.append((name, f"param4 is NaN, which ArduPilot refuses for command "
                               f"{it.command}"))

    cmd = it.command
    fence_cmd = cmd in FENCE_COMMANDS
    rally_cmd = cmd == CMD_NAV_RALLY_POINT
    if is_home:
        pass
    elif mtype == MISSION_TYPE_MISSION and (fence_cmd or rally_cmd):
        msgs.append(("command", f"command {cmd} belongs in a "
                                f"{'fence' if fence_cmd else 'rally'} list, not a mission"))
    elif mtype == MISSION_TYPE_FENCE and not fence_cmd:
        msgs.append(("command", f"command {cmd} is not a fence command (5000-5004)"))
    elif mtype == MISSION_TYPE_RALLY and not rally_cmd:
        msgs.append(("command", f"command {cmd} is not a rally point (5100)"))
    else:
        msgs += _frame_and_command(autopilot, it)
    positional = _positional(autopilot, cmd) or (is_home and cmd in PX4_POSITIONAL)
    if positional and it.frame in (0, 3, 5, 6, 10, 11):
        if not -900_000_000 <= it.x <= 900_000_000:
            msgs.append(("x", f"latitude {it.x / 1e7:.7f} outside [-90, 90]"))
        if not -1_800_000_000 <= it.y <= 1_800_000_000:
            msgs.append(("y", f"longitude {it.y / 1e7:.7f} outside [-180, 180]"))
        home = is_home or (autopilot == "ardupilot" and i == 0)
        if it.x == 0 and it.y == 0 and not home:
            msgs.append(("position", "latitude = longitude = 0 (ArduPilot reads it as "
                                     "'current position'; never intended)"))

    if mtype == MISSION_TYPE_FENCE and cmd in CIRCLE_COMMANDS and not it.param1 > 0:
        msgs.append(("param1", f"circle radius (param1) must be > 0, got {it.param1:g}"))
    return msgs


def _polygon_problems(items: Sequence[MissionItem], start: int = 0) -> list[Problem]:
    """Vertex-count consistency of consecutive polygon vertices (one report per defect)."""
    probs: list[Problem] = []
    i = start
    while i < len(items):
        it = items[i]
        if it.command not in POLYGON_COMMANDS:
            i += 1
            continue
        declared = it.param1
        if not math.isfinite(declared):  # reported as NaN/infinite: take the next vertex's
            j = i + 1
            while j < len(items) and items[j].command == it.command:
                if math.isfinite(items[j].param1):
                    declared = items[j].param1
                    break
                j += 1
            if not math.isfinite(declared):
                i = j
                continue
        n = int(declared + 0.5)
        if n < 3:
            probs.append(Problem(i, f"polygon vertex count (param1) is {declared:g}; "
                                    f"must be >= 3", "param1"))
            j = i + 1
            while (j < len(items) and items[j].command == it.command
                   and _same(items[j].param1, declared)):
                j += 1
            i = j
            continue
        k = 1
        while k < n and i + k < len(items) and items[i + k].command == it.command:
            other = items[i + k]
            if math.isfinite(other.param1) and not _same(other.param1, declared):
                probs.append(Problem(i + k, f"vertex count (param1) {other.param1:g} differs "
                                            f"from its polygon's {n} (item {i})", "param1"))
            k += 1
        if k < n:
            probs.append(Problem(i, f"polygon declares {n} vertices but only {k} follow",
                                 "param1"))
        i += k
    return probs


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def _frame_and_command(autopilot: str, it: MissionItem) -> list[tuple[str, str]]:
    return [("frame" if m.startswith("frame") else "command", m)
            for m in _frame_and_command_msgs(autopilot, it)]


def _frame_and_command_msgs(autopilot: str, it: MissionItem) -> list[str]:
    cmd, frame = it.command, it.frame
    if autopilot == "px4":
        if cmd in PX4_POSITIONAL and frame in (0, 3, 5, 6):
            return []
        if cmd in PX4_MISSION_FRAME and frame == 2:
            return []
        if cmd in PX4_POSITIONAL:
            return [f"frame {frame} not accepted by PX4 for command {cmd} (use 0, 3, 5 or 6)"]
        if cmd in PX4_MISSION_FRAME:
            return [f"frame {frame} not accepted by PX4 for command {cmd} (use 2, "
                    f"MAV_FRAME_MISSION)"]
        return [f"command {cmd} is not supported by PX4 missions"]
    if cmd in ARDU_POSITIONAL:
        if frame in (0, 3, 5, 6, 10, 11):
            return []
        if frame == 2:
            return [f"frame 2 on positional command {cmd}: ArduPilot would read its altitude "
                    f"as AMSL (use 3 for relative, 0 for AMSL)"]
        return [f"frame {frame} not accepted by ArduPilot for command {cmd} (use 0, 3, 5 or 6)"]
    if cmd in ARDU_OTHER:
        return []
    return [f"command {cmd} is not supported by ArduPilot missions"]
