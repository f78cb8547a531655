"""A mission with every kind of map feature, and readers that compare maps with the .plan."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mission_planner.geofence import build_fence
from mission_planner.mission_builder import build_mission
from mission_planner.mission_items import (
    CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    CMD_NAV_FENCE_RETURN_POINT,
    CMD_NAV_RALLY_POINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    MissionItem,
    deg_to_e7,
    renumber,
)
from mission_planner.plan_file import PlanData, make_plan, write_plan
from tests.mission_planner.test_mission_builder import PATH, make_scenario

CIRCLE_RADIUS_M = 35.0


def _fence_extra(lat: float, lon: float) -> list[MissionItem]:
    circle = MissionItem(seq=0, frame=FRAME_GLOBAL, command=CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                         current=0, autocontinue=0, param1=CIRCLE_RADIUS_M, param2=0.0,
                         param3=0.0, param4=0.0, x=deg_to_e7(lat), y=deg_to_e7(lon), z=0.0,
                         mission_type=MISSION_TYPE_FENCE)
    ret = MissionItem(seq=0, frame=FRAME_GLOBAL_RELATIVE_ALT, command=CMD_NAV_FENCE_RETURN_POINT,
                      current=0, autocontinue=0, param1=0.0, param2=0.0, param3=0.0,
                      param4=0.0, x=deg_to_e7(lat + 1e-4), y=deg_to_e7(lon), z=30.0,
                      mission_type=MISSION_TYPE_FENCE)
    return [circle, ret]


def full_plan(autopilot: str = "px4") -> PlanData:
    """Mission, inclusion + exclusion polygons, an exclusion circle, breach return, rally."""
    s = make_scenario()
    b = build_mission(s, 1, PATH, autopilot)
    fence = build_fence(s, [(3, 4), (4, 4), (7, 8)], inclusion=True)
    lat, lon = b.home[0], b.home[1]
    fence = renumber(fence + _fence_extra(lat + 3e-4, lon + 3e-4), 0)
    rally = [MissionItem(seq=0, frame=FRAME_GLOBAL_RELATIVE_ALT, command=CMD_NAV_RALLY_POINT,
                         current=1, autocontinue=1, param1=0.0, param2=0.0, param3=0.0,
                         param4=0.0, x=deg_to_e7(lat + 2e-4), y=deg_to_e7(lon), z=25.0,
                         mission_type=MISSION_TYPE_RALLY)]
    return make_plan(b.items, b.home, autopilot, fence, rally)


def write_full_plan(tmp_path: Path, autopilot: str = "px4") -> Path:
    path = tmp_path / f"full_{autopilot}.plan"
    write_plan(path, full_plan(autopilot))
    return path


def plan_positions(plan_path: Path) -> dict[str, Any]:
    """What the .plan file itself says, in degrees: items' (lat, lon), polygons, rally."""
    doc = json.loads(plan_path.read_text())
    items = [(it["params"][4], it["params"][5]) for it in doc["mission"]["items"]
             if it["frame"] in (0, 3, 5, 6, 10, 11)]
    polygons = [[tuple(p) for p in poly["polygon"]] for poly in doc["geoFence"]["polygons"]]
    circles = [(tuple(c["circle"]["center"]), c["circle"]["radius"])
               for c in doc["geoFence"]["circles"]]
    rally = [tuple(p[:2]) for p in doc["rallyPoints"]["points"]]
    home = tuple(doc["mission"]["plannedHomePosition"][:2])
    return {"items": items, "polygons": polygons, "circles": circles, "rally": rally,
            "home": home}


def same_ring(ring_lonlat: list[tuple[float, float]], plan_latlon: list[tuple[float, float]],
              tol: float = 1e-7) -> bool:
    """A closed CCW lon/lat ring holds exactly the .plan polygon's vertices (any start/turn)."""
    pts = {(round(lat / tol), round(lon / tol)) for lon, lat in ring_lonlat[:-1]}
    want = {(round(lat / tol), round(lon / tol)) for lat, lon in plan_latlon}
    return pts == want and len(ring_lonlat) - 1 == len(plan_latlon)
