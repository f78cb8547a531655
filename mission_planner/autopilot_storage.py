"""What an autopilot keeps of each mission item: the form a download returns.

Autopilots do not store MISSION_ITEM_INT as sent. ArduCopter packs each command into 15
bytes (ArduPilot's AP_Mission: one 16-bit parameter plus a location, or a few packed
fields), so most parameters are dropped, integers are truncated and altitudes are kept in
whole centimetres; PX4 keeps a `mission_item_s` (mavlink_mission.cpp) and re-formats on
download (frames 3 / 0 come back as their `_INT` twins 6 / 5 in INT mode, unused params as
0, yaw through radians). Comparing what was sent with what a vehicle returns is only
meaningful in the stored form: `stored_item(sent, autopilot)` is what the vehicle should
return, and `stored_item` is idempotent, so a vehicle that returns items as sent (mavplan's
SITL in PX4 mode) compares equal too.

References: ArduPilot libraries/AP_Mission/AP_Mission.cpp (mavlink_int_to_mission_cmd,
mission_cmd_to_mavlink_int), PX4 src/modules/mavlink/mavlink_mission.cpp
(parse_mavlink_mission_item, format_mavlink_mission_item); docs/missions.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from mission_planner import mav_cmd as C
from mission_planner.mission_items import (
    AUTOPILOTS,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MISSION_TYPE_MISSION,
    MissionItem,
    f32,
)

__all__ = [
    "ArdupilotRejection",
    "ardupilot_check",
    "autopilot_name",
    "stored_item",
    "stored_plan",
]

# MAV_MISSION_RESULT codes ArduPilot answers an item it cannot store with
MISSION_UNSUPPORTED_FRAME = 2
MISSION_UNSUPPORTED = 3
MISSION_INVALID_PARAM1 = 6
MISSION_INVALID_PARAM5_X = 10
MISSION_INVALID_PARAM6_Y = 11
MISSION_INVALID_PARAM7 = 12
LOCATION_ALT_MAX_M = 83000.0  # ArduPilot's 24-bit centimetre altitude

_F32 = np.float32


class ArdupilotRejection(ValueError):
    """An item ArduPilot refuses to store; `result` is its MAV_MISSION_RESULT."""

    def __init__(self, result: int, message: str) -> None:
        super().__init__(message)
        self.result = result


def autopilot_name(mav_autopilot: int | None) -> str | None:
    """"ardupilot" / "px4" for a HEARTBEAT autopilot field, None for anything else."""
    return {3: "ardupilot", 12: "px4"}.get(mav_autopilot if mav_autopilot is not None else -1)


# ----------------------------------------------------------------------------- ArduPilot

def _u16(v: float) -> float:
    """C's float -> uint16_t as ArduPilot's x86 SITL does it (truncate, wrap)."""
    return float(int(v) & 0xFFFF) if math.isfinite(v) else 0.0


def _u8(v: float) -> float:
    return float(int(v) & 0xFF) if math.isfinite(v) else 0.0


def _i16(v: float) -> float:
    if not math.isfinite(v):
        return 0.0
    n = int(v) & 0xFFFF
    return float(n - 0x10000 if n >= 0x8000 else n)


def _i8(v: float) -> float:
    if not math.isfinite(v):
        return 0.0
    n = int(v) & 0xFF
    return float(n - 0x100 if n >= 0x80 else n)


def _keep(v: float) -> float:
    return f32(v)


def _alt_cm(z: float) -> float:
    """z (m) as ArduPilot stores it (int32 centimetres of z * 100.0f) and returns it."""
    cm = int(_F32(z) * _F32(100.0))
    return float(_F32(cm) / _F32(100.0))


def _sign(v: float) -> float:
    return -1.0 if v < 0 else 1.0


# command -> (stored in a location, params of the download from the item's params)
_Params = Callable[[MissionItem], tuple[float, float, float, float]]
_AP_COPTER: dict[int, tuple[bool, _Params]] = {
    C.MAV_CMD_NAV_WAYPOINT: (True, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_NAV_LOITER_UNLIM: (True, lambda it: (0.0, 0.0,
                                                   _u16(abs(it.param3)) * _sign(it.param3),
                                                   0.0)),
    C.MAV_CMD_NAV_LOITER_TURNS: (True, lambda it: _loiter_turns(it)),
    C.MAV_CMD_NAV_LOITER_TIME: (True, lambda it: (_u16(it.param1), 0.0, _sign(it.param3),
                                                  1.0 if it.param4 > 0 else 0.0)),
    C.MAV_CMD_NAV_RETURN_TO_LAUNCH: (False, lambda it: (0.0, 0.0, 0.0, 0.0)),
    C.MAV_CMD_NAV_LAND: (True, lambda it: (
        _u16(it.param1), 0.0, 0.0, -1.0 if (not math.isnan(it.param4) and it.param4 < 0) else 1.0)),
    C.MAV_CMD_NAV_TAKEOFF: (True, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT: (True, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_NAV_LOITER_TO_ALT: (True, lambda it: (
        0.0, _u16(abs(it.param2)) * _sign(it.param2), 0.0, 1.0 if it.param4 > 0 else 0.0)),
    C.MAV_CMD_NAV_SPLINE_WAYPOINT: (True, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_NAV_GUIDED_ENABLE: (True, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_NAV_DELAY: (False, lambda it: (_keep(it.param1), _i8(it.param2), _i8(it.param3),
                                             _i8(it.param4))),
    C.MAV_CMD_CONDITION_DELAY: (False, lambda it: (_keep(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_CONDITION_DISTANCE: (False, lambda it: (_keep(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_CONDITION_YAW: (False, lambda it: (_keep(it.param1), _keep(it.param2),
                                                 _i8(it.param3), _u8(it.param4))),
    C.MAV_CMD_DO_SET_MODE: (False, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_DO_JUMP: (False, lambda it: (_u16(it.param1), _i16(it.param2), 0.0, 0.0)),
    C.MAV_CMD_DO_CHANGE_SPEED: (False, lambda it: (_u8(it.param1), _keep(it.param2),
                                                   _keep(it.param3), 0.0)),
    C.MAV_CMD_DO_SET_HOME: (True, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_DO_SET_RELAY: (False, lambda it: (_u8(it.param1), _u8(it.param2), 0.0, 0.0)),
    C.MAV_CMD_DO_SET_SERVO: (False, lambda it: (_u8(it.param1), _u16(it.param2), 0.0, 0.0)),
    C.MAV_CMD_DO_LAND_START: (True, lambda it: (0.0, 0.0, 0.0, 0.0)),
    C.MAV_CMD_DO_SET_ROI: (True, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_DO_SET_CAM_TRIGG_DIST: (False, lambda it: (_keep(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_DO_FENCE_ENABLE: (False, lambda it: (_u16(it.param1), 0.0, 0.0, 0.0)),
    C.MAV_CMD_DO_GRIPPER: (False, lambda it: (_u8(it.param1), _u8(it.param2), 0.0, 0.0)),
}
# ArduPilot accepts NaN only in param4 of these (AP_Mission::sanity_check_params)
_NAN_PARAM4 = frozenset({
    C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_NAV_VTOL_TAKEOFF,
})


def _loiter_turns(it: MissionItem) -> tuple[float, float, float, float]:
    turns = min(255, int(it.param1)) if math.isfinite(it.param1) and it.param1 > 0 else 0
    r = abs(it.param3)
    radius = float(int(r)) if r <= 255 else float(min(255, int(r * 0.1))) * 10.0
    return (float(turns), 0.0, -radius if it.param3 < 0 else radius,
            1.0 if it.param4 > 0 else 0.0)


def ardupilot_check(item: MissionItem) -> int:
    """ArduPilot's verdict on storing `item` (mission plan): 0 accepted, else the
    MAV_MISSION_RESULT it answers (UNSUPPORTED, INVALID_PARAMn, UNSUPPORTED_FRAME).

    Parameters
    ----------
    item : MissionItem
        One item of a mission (mission_type 0) as uploaded.

    Returns
    -------
    int
        A MAV_MISSION_RESULT value.
    """
    rule = _AP_COPTER.get(item.command)
    if rule is None:
        return MISSION_UNSUPPORTED
    params = (item.param1, item.param2, item.param3, item.param4)
    for k, v in enumerate(params):
        if math.isinf(v) or (math.isnan(v) and not (k == 3 and item.command in _NAN_PARAM4)):
            return MISSION_INVALID_PARAM1 + k
    if rule[0]:
        if not -900_000_000 <= item.x <= 900_000_000:
            return MISSION_INVALID_PARAM5_X
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return MISSION_INVALID_PARAM6_Y
        if math.isnan(item.z) or abs(item.z) >= LOCATION_ALT_MAX_M:
            return MISSION_INVALID_PARAM7
        if item.frame not in (FRAME_MISSION, FRAME_GLOBAL, FRAME_GLOBAL_INT,
                              FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            return MISSION_UNSUPPORTED_FRAME
    return 0


def _ardupilot_stored(item: MissionItem) -> MissionItem:
    if item.mission_type != MISSION_TYPE_MISSION:
        return _generic(item)
    verdict = ardupilot_check(item)
    if verdict:
        raise ArdupilotRejection(verdict, f"item {item.seq}: ArduPilot refuses command "
                                          f"{item.command} (MAV_MISSION_RESULT {verdict})")
    located, params = _AP_COPTER[item.command]
    p1, p2, p3, p4 = params(item)
    if located:
        relative = item.frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)
        frame = FRAME_GLOBAL_RELATIVE_ALT if relative else FRAME_GLOBAL
        x, y, z = item.x, item.y, _alt_cm(item.z)
    else:
        frame, x, y, z = FRAME_GLOBAL, 0, 0, 0.0
    return replace(item, frame=frame, current=0, autocontinue=1, param1=f32(p1),
                   param2=f32(p2), param3=f32(p3), param4=f32(p4), x=x, y=y, z=z)


def _ardupilot_home(home: tuple[float, float, float], seq: int = 0) -> MissionItem:
    lat, lon, alt = home
    return MissionItem(seq=seq, frame=FRAME_GLOBAL, command=16, current=0, autocontinue=1,
                       param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                       x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=_alt_cm(alt))


# ----------------------------------------------------------------------------- PX4

_PX4_POSITION_PARAMS: dict[int, Callable[[MissionItem], tuple[float, float, float, float]]] = {
    16: lambda it: (it.param1, it.param2, 0.0, _yaw(it.param4)),       # NAV_WAYPOINT
    17: lambda it: (0.0, 0.0, it.param3, _yaw(it.param4)),             # LOITER_UNLIM
    19: lambda it: (it.param1, it.param2, it.param3, it.param4),       # LOITER_TIME
    21: lambda it: (0.0, it.param2, 0.0, _yaw(it.param4)),             # NAV_LAND
    22: lambda it: (0.0, 0.0, 0.0, _yaw(it.param4)),                   # NAV_TAKEOFF
    31: lambda it: (it.param1, it.param2, 0.0, it.param4),             # LOITER_TO_ALT
    84: lambda it: (0.0, 0.0, 0.0, _yaw(it.param4)),                   # VTOL_TAKEOFF
    85: lambda it: (0.0, 0.0, 0.0, _yaw(it.param4)),                   # VTOL_LAND
    5000: lambda it: (0.0, 0.0, 0.0, 0.0),                             # FENCE_RETURN_POINT
    5001: lambda it: (float(int(it.param1 + 0.5)), 0.0, 0.0, 0.0),     # polygon vertices
    5002: lambda it: (float(int(it.param1 + 0.5)), 0.0, 0.0, 0.0),
    5003: lambda it: (it.param1, 0.0, 0.0, 0.0),                       # circles: radius
    5004: lambda it: (it.param1, 0.0, 0.0, 0.0),
    5100: lambda it: (0.0, 0.0, 0.0, 0.0),                             # RALLY_POINT
}


def _yaw(deg: float) -> float:
    """PX4 keeps yaw as wrap_2pi(radians(p4)) and returns degrees of it."""
    if not math.isfinite(deg):
        return deg
    rad = float(_F32(math.radians(deg))) % (2 * math.pi)
    return float(_F32(math.degrees(rad)))


def _px4_stored(item: MissionItem) -> MissionItem:
    if item.frame == FRAME_MISSION:
        p1, p2 = item.param1, item.param2
        if item.command == 177:  # DO_JUMP: index and repeat count as integers
            p1, p2 = float(int(p1)), float(int(p2))
        return replace(item, current=0, param1=f32(p1), param2=f32(p2))
    rule = _PX4_POSITION_PARAMS.get(item.command)
    if rule is None or item.frame not in (FRAME_GLOBAL, FRAME_GLOBAL_INT,
                                          FRAME_GLOBAL_RELATIVE_ALT,
                                          FRAME_GLOBAL_RELATIVE_ALT_INT):
        return _generic(item)
    relative = item.frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)
    p1, p2, p3, p4 = rule(item)
    return replace(item, frame=FRAME_GLOBAL_RELATIVE_ALT_INT if relative else FRAME_GLOBAL_INT,
                   current=0, param1=f32(p1), param2=f32(p2), param3=f32(p3), param4=f32(p4),
                   z=f32(item.z))


def _generic(item: MissionItem) -> MissionItem:
    return replace(item, current=0)


# ----------------------------------------------------------------------------- public

def stored_item(item: MissionItem, autopilot: str) -> MissionItem:
    """The item as `autopilot` stores it and returns it on download (`current` cleared:
    on download it marks the vehicle's current item, which is not part of the item).

    Parameters
    ----------
    item : MissionItem
        An item as uploaded (or as downloaded: the function is idempotent).
    autopilot : str
        "ardupilot" (ArduCopter's storage rules) or "px4".

    Returns
    -------
    MissionItem
        The stored form.

    Raises
    ------
    ValueError
        Unknown autopilot.
    ArdupilotRejection
        ArduPilot would refuse the item (its MAV_MISSION_RESULT in `.result`).
    """
    if autopilot == "ardupilot":
        return _ardupilot_stored(item)
    if autopilot == "px4":
        return _px4_stored(item)
    raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")


def stored_plan(items: Sequence[MissionItem], autopilot: str,
                home: tuple[float, float, float] | None = None) -> list[MissionItem]:
    """A whole plan in stored form. For ArduPilot missions seq 0 is the vehicle's home:
    with `home` (lat, lon, alt AMSL) it becomes that home, else it is kept as given.

    Parameters
    ----------
    items : sequence of MissionItem
        The plan, seq 0..N-1.
    autopilot : str
        "ardupilot" or "px4".
    home : (lat, lon, alt) or None
        The vehicle's home (ArduPilot missions only).

    Returns
    -------
    list of MissionItem
        The plan as the vehicle would return it on download.
    """
    out = []
    for it in items:
        if (autopilot == "ardupilot" and it.seq == 0
                and it.mission_type == MISSION_TYPE_MISSION):
            out.append(_ardupilot_home(home, 0) if home is not None
                       else stored_item(it, autopilot))
        else:
            out.append(stored_item(it, autopilot))
    return out
