"""MISSION_ITEM_INT as a value type, plus the MAVLink constants missions are built from.

The field set is exactly MISSION_ITEM_INT's (docs/protocol.md#messages) so that an item
goes on the wire, into MAVSDK and into files without translation.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields, replace

from mission_planner.errors import MissionFileError

# MAV_FRAME
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11

# MAV_CMD
CMD_NAV_WAYPOINT = 16
CMD_NAV_LOITER_UNLIM = 17
CMD_NAV_LOITER_TIME = 19
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_CHANGE_SPEED = 178
CMD_NAV_FENCE_RETURN_POINT = 5000
CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
CMD_NAV_FENCE_CIRCLE_INCLUSION = 5003
CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
CMD_NAV_RALLY_POINT = 5100

# MAV_MISSION_TYPE
MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2
MISSION_TYPE_ALL = 255

MISSION_TYPE_NAMES = {"mission": MISSION_TYPE_MISSION, "fence": MISSION_TYPE_FENCE,
                      "rally": MISSION_TYPE_RALLY}


def _same_float(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT; x/y are degE7 for global frames. NaN compares equal to NaN."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION_TYPE_MISSION

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, float) or isinstance(b, float):
                if not _same_float(float(a), float(b)):
                    return False
            elif a != b:
                return False
        return True

    def __hash__(self) -> int:
        return hash((self.seq, self.command, self.x, self.y, self.mission_type))

    def with_seq(self, seq: int, current: int | None = None) -> MissionItem:
        return replace(self, seq=seq, current=self.current if current is None else current)


def renumber(items: list[MissionItem], current_seq: int = 0) -> list[MissionItem]:
    """Seq 0..N-1 in order, exactly one item current (MAVSDK insists on it for missions)."""
    return [it.with_seq(i, 1 if i == current_seq else 0) for i, it in enumerate(items)]


def deg_to_e7(deg: float) -> int:
    return int(round(deg * 1e7))


# --------------------------------------------------------------------------- additions

CMD_DO_JUMP = 177
MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2

AUTOPILOTS = ("px4", "ardupilot")
FIRMWARE_TYPE = {"px4": MAV_AUTOPILOT_PX4, "ardupilot": MAV_AUTOPILOT_ARDUPILOTMEGA}

GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                           FRAME_GLOBAL_RELATIVE_ALT_INT})
FENCE_COMMANDS = frozenset({CMD_NAV_FENCE_RETURN_POINT, CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                            CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, CMD_NAV_FENCE_CIRCLE_INCLUSION,
                            CMD_NAV_FENCE_CIRCLE_EXCLUSION})
POLYGON_COMMANDS = frozenset({CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                              CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION})
CIRCLE_COMMANDS = frozenset({CMD_NAV_FENCE_CIRCLE_INCLUSION, CMD_NAV_FENCE_CIRCLE_EXCLUSION})


def f32(value: float) -> float:
    """The value MISSION_ITEM_INT's float32 fields carry: what MAVSDK and the wire keep.

    A finite value beyond float32's range becomes infinity, as in a C cast."""
    try:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    except OverflowError:
        return math.copysign(math.inf, value)


def home_item(home: tuple[float, float, float], current: int = 0) -> MissionItem:
    """ArduPilot's seq-0 home placeholder (docs/missions.md#home): home position, AMSL frame.

    The vehicle ignores its content; we use MAV_FRAME_GLOBAL (0) rather than the superseded
    GLOBAL_INT (5) that MAVSDK's importer writes (docs/missions.md#frames).
    """
    lat, lon, alt = home
    return MissionItem(seq=0, frame=FRAME_GLOBAL, command=CMD_NAV_WAYPOINT, current=current,
                       autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                       x=deg_to_e7(lat), y=deg_to_e7(lon), z=f32(alt),
                       mission_type=MISSION_TYPE_MISSION)


def fence_groups(fence: Sequence[MissionItem], src: str) -> Iterator[Sequence[MissionItem]]:
    """The shapes of a FENCE list in order: each polygon's vertices together (param1 is
    their count, on every vertex), each circle and the breach return point alone.

    Raises
    ------
    MissionFileError
        A polygon whose vertex count disagrees with its consecutive vertices, or an item
        that is no fence item (`src: fence item I: ...`).
    """
    i = 0
    while i < len(fence):
        it = fence[i]
        if it.command in POLYGON_COMMANDS:
            n = int(it.param1 + 0.5)
            group = fence[i:i + n]
            if n < 3 or len(group) != n or any(g.command != it.command for g in group):
                raise MissionFileError(f"{src}: fence item {i}: polygon of {n} vertices is "
                                       f"inconsistent (run mavplan check)")
        elif it.command in CIRCLE_COMMANDS or it.command == CMD_NAV_FENCE_RETURN_POINT:
            group = fence[i:i + 1]
        else:
            raise MissionFileError(f"{src}: fence item {i}: command {it.command} is not a "
                                   f"fence item")
        yield group
        i += len(group)
