"""Grid paths to MISSION_ITEM_INT lists for PX4 or ArduPilot.

Layout (docs/missions.md#mission-layout-the-two-flavours):
- px4:       0 NAV_TAKEOFF, 1 DO_CHANGE_SPEED, NAV_WAYPOINT..., ending
- ardupilot: 0 home placeholder, 1 NAV_TAKEOFF, 2 DO_CHANGE_SPEED, NAV_WAYPOINT..., ending
The ending is scenario.fleet.ending: `land` (NAV_LAND at the goal), `loiter`
(NAV_LOITER_UNLIM at the goal) or `rtl` (NAV_RETURN_TO_LAUNCH).

Frame choice: every positional item uses MAV_FRAME_GLOBAL_RELATIVE_ALT (3) with degE7
x/y. Frame 6 (GLOBAL_RELATIVE_ALT_INT) means the same on the wire, but upstream marks it
superseded by 3 (docs/missions.md#frames), and QGroundControl's .plan files and MAVSDK's importer
both use 3, so 3 round-trips through every tool we talk to unchanged. Non-positional
commands (DO_CHANGE_SPEED, RTL) use MAV_FRAME_MISSION (2): PX4 rejects them in any
other frame. Altitudes are relative to home because the scenario gives no terrain.

Exactly one item has current=1: the first one (seq 0). That is what QGroundControl
uploads and what MAVSDK's client insists on (docs/protocol.md#sequences). Float fields are rounded
to
float32 here, so what we build equals what comes back from the wire or from MAVSDK.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from mission_planner.geodesy import georef_for
from mission_planner.mission_items import (
    AUTOPILOTS,
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    MISSION_TYPE_MISSION,
    MissionItem,
    deg_to_e7,
    f32,
    home_item,
    renumber,
)
from mission_planner.scenario import Cell, Scenario
from mission_planner.waypoints import acceptance_radius_m, expand_path, reduce_path

NAN = float("nan")
SPEED_TYPE_GROUND = 1.0  # DO_CHANGE_SPEED param1: fleet speeds are ground speeds


@dataclass(frozen=True)
class MissionBuild:
    """A built mission and how its waypoints map back to cells.

    waypoint_cells[k] is the cell of the k-th NAV_WAYPOINT, whose seq is
    first_waypoint_seq + k; home is (lat, lon, alt AMSL) of the UAV's start cell centre.
    """

    items: list[MissionItem]
    first_waypoint_seq: int
    waypoint_cells: list[Cell]
    home: tuple[float, float, float]


def _positional(command: int, lat: float, lon: float, alt: float,
                p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
                p4: float = NAN) -> MissionItem:
    return MissionItem(seq=0, frame=FRAME_GLOBAL_RELATIVE_ALT, command=command, current=0,
                       autocontinue=1, param1=f32(p1), param2=f32(p2), param3=f32(p3),
                       param4=f32(p4), x=deg_to_e7(lat), y=deg_to_e7(lon), z=f32(alt),
                       mission_type=MISSION_TYPE_MISSION)


def _non_positional(command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
                    p4: float = 0.0) -> MissionItem:
    return MissionItem(seq=0, frame=FRAME_MISSION, command=command, current=0,
                       autocontinue=1, param1=f32(p1), param2=f32(p2), param3=f32(p3),
                       param4=f32(p4), x=0, y=0, z=0.0, mission_type=MISSION_TYPE_MISSION)


def home_of(scenario: Scenario, uav_id: int) -> tuple[float, float, float]:
    """The planned home: the UAV's start cell centre, at 0 m AMSL (no terrain is modelled)."""
    lat, lon = georef_for(scenario.grid).cell_center(scenario.uav(uav_id).start)
    return (lat, lon, 0.0)


def build_mission(scenario: Scenario, uav_id: int, path: Sequence[Cell],
                  autopilot: str = "px4", include_takeoff: bool = True) -> MissionBuild:
    """The mission that flies `path` (a list of neighbouring cells, start first).

    With a takeoff the NAV_TAKEOFF sits at path[0] and the waypoints are the reduced
    path after it; without (a replacement mission uploaded in flight) the first waypoint
    is path[0] itself, so the vehicle first returns to the centre of the cell it is in.

    Parameters
    ----------
    scenario : Scenario
        Gives the grid's geo-reference, the altitude, speed and ending of the fleet.
    uav_id : int
        The UAV of the fleet the mission is for.
    path : sequence of cells
        Neighbouring (x, y) cells, e.g. `plan_fleet(...).paths[uav_id]`.
    autopilot : {"px4", "ardupilot"}
        The mission layout (docs/missions.md#mission-layout-the-two-flavours).
    include_takeoff : bool
        False for a replacement mission uploaded in flight.

    Returns
    -------
    MissionBuild
        The items (seq from 0), the home position and the waypoint-to-cell map.

    Raises
    ------
    ValueError
        Unknown autopilot, or an empty path.
    """
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
    if not path:
        raise ValueError(f"UAV {uav_id}: empty path")
    uav = scenario.uav(uav_id)
    grid = scenario.grid
    fleet = scenario.fleet
    georef = georef_for(grid)
    alt = fleet.altitude_m
    home = home_of(scenario, uav_id)

    cells = reduce_path(path, grid.cell_size_m, fleet.max_leg_m)
    wp_cells = cells[1:] if include_takeoff else cells
    items: list[MissionItem] = []
    if autopilot == "ardupilot":
        items.append(home_item(home))
    if include_takeoff:
        lat0, lon0 = georef.cell_center(cells[0])
        items.append(_positional(CMD_NAV_TAKEOFF, lat0, lon0, alt))
    items.append(_non_positional(CMD_DO_CHANGE_SPEED, SPEED_TYPE_GROUND, uav.speed_mps, -1.0))
    first_wp = len(items)
    radius = acceptance_radius_m(grid.cell_size_m)
    if wp_cells:
        lats, lons = georef.cell_centers(wp_cells)
        for la, lo in zip(lats, lons, strict=True):
            items.append(_positional(CMD_NAV_WAYPOINT, float(la), float(lo), alt, p2=radius))
    goal_lat, goal_lon = georef.cell_center(cells[-1])
    ending = fleet.ending
    if ending == "land":
        items.append(_positional(CMD_NAV_LAND, goal_lat, goal_lon, 0.0))
    elif ending == "loiter":
        items.append(_positional(CMD_NAV_LOITER_UNLIM, goal_lat, goal_lon, alt))
    elif ending == "rtl":
        items.append(_non_positional(CMD_NAV_RETURN_TO_LAUNCH))
    else:  # scenario.py validates endings; keep the builder honest anyway
        raise ValueError(f"unknown ending {ending!r}")
    return MissionBuild(items=renumber(items, 0), first_waypoint_seq=first_wp,
                        waypoint_cells=list(wp_cells), home=home)


def mission_path(scenario: Scenario, items: Sequence[MissionItem],
                 autopilot: str = "px4") -> list[Cell] | None:
    """The cells a mission of `build_mission` flies, read back from its items (what a
    vehicle holds, e.g. after the agent restarted in flight).

    Parameters
    ----------
    scenario : Scenario
        Gives the grid's geo-reference.
    items : sequence of MissionItem
        The mission as downloaded: NAV_TAKEOFF and NAV_WAYPOINT positions, in seq order.
    autopilot : {"px4", "ardupilot"}
        ArduPilot's seq 0 is its home position, not a place to fly to.

    Returns
    -------
    Neighbouring cells, first waypoint (or take-off cell) first; None when a waypoint lies
    off the grid or two consecutive ones share no grid direction (not a mission built
    here), or the mission flies nowhere.
    """
    georef = georef_for(scenario.grid)
    cells: list[Cell] = []
    for it in sorted(items, key=lambda i: i.seq):
        if autopilot == "ardupilot" and it.seq == 0:
            continue
        if it.command not in (CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT):
            continue
        cell = georef.cell_of(it.x / 1e7, it.y / 1e7)
        if cell is None:
            if it.command == CMD_NAV_TAKEOFF:
                continue  # a take-off without a position climbs where the vehicle stands
            return None
        cells.append(cell)
    return expand_path(cells) or None
