"""Missions, plans and danger maps as map features, for GIS tools (QGIS, Google Earth, geojson.io).

One neutral list of features (`MapFeature`) feeds both writers, `geojson_file` and `kml_file`,
so a `.plan` looks the same in either format. Positions are WGS84 (lon, lat) degrees taken
from the mission items' degE7 integers (exact to 1e-7 degrees) or, for grid cells, from the
grid georeference (`geodesy.GridGeoref`). Polygon rings are closed and counter-clockwise
seen from above (RFC 7946's right-hand rule; KML asks the same). Altitudes stay with each
feature (`alts`) and its `alt_ref` property, because a mission's altitudes are relative to
home, not the ellipsoidal heights a GeoJSON position's third number would mean.
docs/missions.md ("Maps: GeoJSON and KML") lists the features and their properties.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mission_planner import mission_items as mi
from mission_planner.geodesy import WGS84, georef_for
from mission_planner.mission_items import MissionItem
from mission_planner.plan_file import PlanData
from mission_planner.scenario import Cell, Grid, Scenario

__all__ = [
    "CIRCLE_VERTICES",
    "DANGER_ALL_CELLS_UP_TO",
    "DANGER_MIN_P",
    "MapFeature",
    "UavRoute",
    "cell_features",
    "danger_features",
    "fence_features",
    "mission_features",
    "plan_features",
]

# A fence circle becomes a polygon of this many vertices (neither format has circles).
CIRCLE_VERTICES = 72
# Danger maps: every cell up to this many cells, else only cells with P_s >= DANGER_MIN_P.
DANGER_ALL_CELLS_UP_TO = 10_000
DANGER_MIN_P = 0.01

LonLat = tuple[float, float]

_COMMAND_NAMES: dict[int, str] = {
    value: "MAV_CMD_" + name[len("CMD_"):]
    for name, value in vars(mi).items() if name.startswith("CMD_") and isinstance(value, int)
}
_FRAME_ALT_REF = {mi.FRAME_GLOBAL: "amsl", mi.FRAME_GLOBAL_INT: "amsl",
                  mi.FRAME_GLOBAL_RELATIVE_ALT: "home", mi.FRAME_GLOBAL_RELATIVE_ALT_INT: "home",
                  mi.FRAME_GLOBAL_TERRAIN_ALT: "terrain",
                  mi.FRAME_GLOBAL_TERRAIN_ALT_INT: "terrain"}


@dataclass(frozen=True)
class MapFeature:
    """One geometry with its properties; `coords` are (lon, lat), a Polygon's ring closed."""

    kind: str
    geometry: str  # "Point", "LineString" or "Polygon"
    coords: tuple[LonLat, ...]
    properties: dict[str, Any] = field(default_factory=dict)
    alts: tuple[float, ...] | None = None  # metres, one per position, meaning: alt_ref
    alt_ref: str = "ground"  # "amsl", "home", "terrain" or "ground" (clamped)
    name: str = ""


@dataclass(frozen=True)
class UavRoute:
    """What `mavplan plan --out` knows about one UAV: its cell path and its written .plan."""

    uav_id: int
    path: Sequence[Cell]
    plan: PlanData
    properties: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- geometry kernels

def _deg(e7: int) -> float:
    return e7 / 1e7


def _signed_area(ring: Sequence[LonLat]) -> float:
    """Shoelace area in the lon/lat plane: positive when counter-clockwise."""
    a = 0.0
    for (x0, y0), (x1, y1) in zip(ring, ring[1:], strict=False):
        a += x0 * y1 - x1 * y0
    return a / 2.0


def _ccw_closed(ring: Sequence[LonLat]) -> tuple[LonLat, ...]:
    pts = list(ring)
    if pts and pts[0] == pts[-1]:
        pts = pts[:-1]
    pts.append(pts[0])
    if _signed_area(pts) < 0:
        pts.reverse()
    return tuple(pts)


def _circle_ring(lat: float, lon: float, radius_m: float) -> tuple[LonLat, ...]:
    """Geodesic circle on WGS84, CIRCLE_VERTICES vertices (azimuths decreasing: CCW)."""
    az = np.linspace(360.0, 0.0, CIRCLE_VERTICES, endpoint=False)
    lons, lats, _ = WGS84.fwd(np.full(az.shape, lon), np.full(az.shape, lat), az,
                              np.full(az.shape, radius_m))
    return _ccw_closed([(float(a), float(b)) for a, b in zip(lons, lats, strict=True)])


def _cell_rings(grid: Grid, cells: npt.NDArray[np.int64]) -> list[tuple[LonLat, ...]]:
    """Corner rings of many cells (shape (n, 2) of x, y), vectorised through the georeference."""
    if len(cells) == 0:
        return []
    corners = np.array([(0, 0), (1, 0), (1, 1), (0, 1), (0, 0)], float)  # CCW in grid units
    u = cells[:, 0:1] + corners[None, :, 0]
    v = cells[:, 1:2] + corners[None, :, 1]
    lat, lon = georef_for(grid).grid_to_latlon(u.ravel(), v.ravel())
    lat = lat.reshape(u.shape)
    lon = lon.reshape(u.shape)
    return [_ccw_closed(list(zip(lon[i].tolist(), lat[i].tolist(), strict=True)))
            for i in range(len(cells))]


def _clean(value: float) -> float | None:
    """JSON-safe number: NaN (a MAVLink "default") becomes None."""
    return None if math.isnan(value) else value


# --------------------------------------------------------------------------- mission files

def _item_properties(it: MissionItem) -> dict[str, Any]:
    props: dict[str, Any] = {"seq": it.seq, "command": it.command, "frame": it.frame,
                             "alt_m": _clean(it.z), "param1": _clean(it.param1),
                             "param2": _clean(it.param2), "param3": _clean(it.param3),
                             "param4": _clean(it.param4)}
    if it.command in _COMMAND_NAMES:
        props["command_name"] = _COMMAND_NAMES[it.command]
    return props


def fence_features(fence: Sequence[MissionItem], src: str = "<fence>") -> list[MapFeature]:
    """Fence polygons, circles (as polygons) and the breach return point of a FENCE list.

    Raises
    ------
    MissionFileError
        A polygon whose vertex count (param1) disagrees with its consecutive vertices.
    """
    out: list[MapFeature] = []
    for group in mi.fence_groups(fence, src):
        it = group[0]
        if it.command in mi.POLYGON_COMMANDS:
            n = len(group)
            inclusion = it.command == mi.CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            ring = _ccw_closed([(_deg(g.y), _deg(g.x)) for g in group])
            out.append(MapFeature("fence_polygon", "Polygon", ring,
                                  {"inclusion": inclusion, "first_seq": it.seq,
                                   "vertices": n},
                                  name=f"{'inclusion' if inclusion else 'exclusion'} fence "
                                       f"{it.seq}"))
        elif it.command in mi.CIRCLE_COMMANDS:
            inclusion = it.command == mi.CMD_NAV_FENCE_CIRCLE_INCLUSION
            lat, lon = _deg(it.x), _deg(it.y)
            out.append(MapFeature("fence_circle", "Polygon", _circle_ring(lat, lon, it.param1),
                                  {"inclusion": inclusion, "seq": it.seq,
                                   "radius_m": it.param1, "center": [lon, lat]},
                                  name=f"{'inclusion' if inclusion else 'exclusion'} circle "
                                       f"{it.seq}"))
        else:
            out.append(MapFeature("breach_return", "Point", ((_deg(it.y), _deg(it.x)),),
                                  {"seq": it.seq, "alt_m": it.z}, (it.z,),
                                  _FRAME_ALT_REF.get(it.frame, "home"), "breach return"))
    return out


def mission_features(data: PlanData, src: str = "<plan>") -> list[MapFeature]:
    """Home, every positional mission item, the flight line, the fence and the rally points.

    Items without a position (frame MAV_FRAME_MISSION: DO_CHANGE_SPEED, RETURN_TO_LAUNCH, ...)
    have no point. ArduPilot's seq-0 home placeholder is a point but not part of the line.

    Raises
    ------
    MissionFileError
        An inconsistent fence polygon.
    """
    lat, lon, alt = data.home
    out = [MapFeature("home", "Point", ((lon, lat),), {"alt_m": alt}, (alt,), "amsl", "home")]
    line: list[LonLat] = []
    line_alts: list[float] = []
    line_refs: set[str] = set()
    skip_home = data.autopilot == "ardupilot"
    for it in data.mission:
        if it.frame not in _FRAME_ALT_REF:
            continue
        pos = (_deg(it.y), _deg(it.x))
        ref = _FRAME_ALT_REF[it.frame]
        name = f"{it.seq}: {_COMMAND_NAMES.get(it.command, str(it.command))}"
        out.append(MapFeature("mission_item", "Point", (pos,), _item_properties(it), (it.z,),
                              ref, name))
        if skip_home and it.seq == 0:
            continue
        line.append(pos)
        line_alts.append(it.z)
        line_refs.add(ref)
    if len(line) >= 2:
        ref = line_refs.pop() if len(line_refs) == 1 else "home"
        out.append(MapFeature("flight_line", "LineString", tuple(line),
                              {"items": len(line)}, tuple(line_alts), ref, "flight line"))
    out += fence_features(data.fence, src)
    for r in data.rally:
        out.append(MapFeature("rally_point", "Point", ((_deg(r.y), _deg(r.x)),),
                              {"seq": r.seq, "alt_m": r.z}, (r.z,),
                              _FRAME_ALT_REF.get(r.frame, "home"), f"rally {r.seq}"))
    return out


# --------------------------------------------------------------------------- plans and grids

def cell_features(grid: Grid, cells: Sequence[Cell], kind: str,
                  properties: Sequence[dict[str, Any]]) -> list[MapFeature]:
    """One polygon per cell (its four corners), with the given properties and `cell`."""
    rings = _cell_rings(grid, np.asarray(cells, np.int64).reshape(-1, 2))
    return [MapFeature(kind, "Polygon", ring, {"cell": [int(c[0]), int(c[1])], **props},
                       name=f"{kind} ({c[0]}, {c[1]})")
            for c, ring, props in zip(cells, rings, properties, strict=True)]


def danger_features(grid: Grid, danger: npt.NDArray[np.float64],
                    min_p: float | None = None) -> list[MapFeature]:
    """The danger map P_s as cell polygons with property `p_shot`.

    Parameters
    ----------
    grid
        The scenario's grid.
    danger
        P_s per cell, shape (ny, nx).
    min_p
        Keep cells with P_s >= min_p. Default: every cell for grids of at most
        DANGER_ALL_CELLS_UP_TO cells, else DANGER_MIN_P (a 1024 x 1024 grid would be
        hundreds of megabytes otherwise).

    Returns
    -------
    list of MapFeature, in row-major order (y, then x).
    """
    if min_p is None:
        min_p = 0.0 if grid.n_cells <= DANGER_ALL_CELLS_UP_TO else DANGER_MIN_P
    ys, xs = np.nonzero(danger >= min_p)
    cells = [(int(x), int(y)) for x, y in zip(xs, ys, strict=True)]
    props = [{"p_shot": float(danger[y, x])} for x, y in cells]
    return cell_features(grid, cells, "danger", props)


def _tag(features: Iterable[MapFeature], uav_id: int) -> list[MapFeature]:
    return [MapFeature(f.kind, f.geometry, f.coords, {"uav": uav_id, **f.properties}, f.alts,
                       f.alt_ref, f"uav{uav_id} {f.name}") for f in features]


def plan_features(scenario: Scenario, routes: Sequence[UavRoute],
                  danger: npt.NDArray[np.float64] | None = None) -> list[MapFeature]:
    """Everything `mavplan plan --out` planned, for plan.geojson.

    Per UAV (property `uav`): the planned path through the cell centres, the start and
    goal cells, and its .plan's features (home, waypoints, flight line, geofence). With
    `danger`, the danger map as in `danger_features`.

    Parameters
    ----------
    scenario
        The planned scenario (its grid georeferences the cells).
    routes
        One UavRoute per UAV.
    danger
        P_s per cell, or None for no danger map.

    Returns
    -------
    list of MapFeature
    """
    grid = scenario.grid
    georef = georef_for(grid)
    out: list[MapFeature] = []
    for r in sorted(routes, key=lambda r: r.uav_id):
        lats, lons = georef.cell_centers(list(r.path))
        line = tuple(zip(lons.tolist(), lats.tolist(), strict=True))
        geometry = "LineString" if len(line) >= 2 else "Point"
        own = [MapFeature("path", geometry, line,
                          {"cells": [[int(c[0]), int(c[1])] for c in r.path], **r.properties},
                          name="path")]
        own += cell_features(grid, [r.path[0]], "start", [{}])
        own += cell_features(grid, [r.path[-1]], "goal", [{}])
        own += mission_features(r.plan, f"uav{r.uav_id}.plan")
        out += _tag(own, r.uav_id)
    if danger is not None:
        out += danger_features(grid, danger)
    return out
