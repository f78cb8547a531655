"""GeoJSON read back through shapely: valid geometry, RFC 7946 rules, the .plan's coordinates."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon, shape
from shapely.ops import unary_union

from mission_planner.geodesy import WGS84, georef_for
from mission_planner.geojson_file import geojson_text, write_geojson
from mission_planner.map_features import (
    DANGER_ALL_CELLS_UP_TO,
    DANGER_MIN_P,
    danger_features,
    mission_features,
)
from mission_planner.plan_file import read_plan
from mission_planner.scenario import Grid
from tests.mission_planner.map_helpers import (
    CIRCLE_RADIUS_M,
    plan_positions,
    same_ring,
    write_full_plan,
)


def load(tmp_path: Path, autopilot: str = "px4") -> tuple[dict, dict]:
    plan = write_full_plan(tmp_path, autopilot)
    out = tmp_path / "m.geojson"
    write_geojson(out, mission_features(read_plan(plan)), "m")
    return json.loads(out.read_text()), plan_positions(plan)


def of_kind(doc: dict, kind: str) -> list[dict]:
    return [f for f in doc["features"] if f["properties"]["kind"] == kind]


def test_every_feature_is_valid_shapely_geometry(tmp_path: Path) -> None:
    doc, _ = load(tmp_path)
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    kinds = set()
    for f in doc["features"]:
        geom = shape(f["geometry"])
        assert geom.is_valid, f["properties"]
        kinds.add(f["properties"]["kind"])
    assert kinds == {"home", "mission_item", "flight_line", "fence_polygon", "fence_circle",
                     "breach_return", "rally_point"}


def test_polygon_rings_are_closed_and_counter_clockwise(tmp_path: Path) -> None:
    doc, _ = load(tmp_path)
    polys = [f for f in doc["features"] if f["geometry"]["type"] == "Polygon"]
    assert len(polys) >= 4
    for f in polys:
        ring = f["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1]
        poly = shape(f["geometry"])
        assert isinstance(poly, Polygon) and poly.exterior.is_ccw


def test_items_fence_rally_and_home_match_the_plan_to_1e7_degrees(tmp_path: Path) -> None:
    doc, want = load(tmp_path)
    items = [(f["geometry"]["coordinates"][1], f["geometry"]["coordinates"][0])
             for f in of_kind(doc, "mission_item")]
    assert len(items) == len(want["items"]) > 3
    assert np.max(np.abs(np.array(items) - np.array(want["items"]))) <= 1e-7
    rings = [f["geometry"]["coordinates"][0] for f in of_kind(doc, "fence_polygon")]
    assert len(rings) == len(want["polygons"])
    for ring, poly in zip(rings, want["polygons"], strict=True):
        assert same_ring([tuple(p) for p in ring], poly)
    rally = [tuple(f["geometry"]["coordinates"][::-1]) for f in of_kind(doc, "rally_point")]
    assert np.max(np.abs(np.array(rally) - np.array(want["rally"]))) <= 1e-7
    home = of_kind(doc, "home")[0]["geometry"]["coordinates"]
    assert abs(home[0] - want["home"][1]) <= 1e-7 and abs(home[1] - want["home"][0]) <= 1e-7


def test_flight_line_joins_the_positional_items_in_seq_order(tmp_path: Path) -> None:
    doc, want = load(tmp_path)
    line = shape(of_kind(doc, "flight_line")[0]["geometry"])
    assert isinstance(line, LineString)
    got = [(lat, lon) for lon, lat in line.coords]
    assert np.max(np.abs(np.array(got) - np.array(want["items"]))) <= 1e-7


def test_ardupilot_home_placeholder_is_a_point_but_not_on_the_line(tmp_path: Path) -> None:
    doc, _ = load(tmp_path, "ardupilot")
    points = of_kind(doc, "mission_item")
    line = of_kind(doc, "flight_line")[0]
    assert points[0]["properties"]["seq"] == 0
    assert len(line["geometry"]["coordinates"]) == len(points) - 1


def test_fence_circle_is_a_geodesic_circle_of_its_radius(tmp_path: Path) -> None:
    doc, want = load(tmp_path)
    (circle,) = of_kind(doc, "fence_circle")
    (center, radius), = want["circles"]
    assert circle["properties"]["radius_m"] == radius == CIRCLE_RADIUS_M
    ring = np.array(circle["geometry"]["coordinates"][0], float)
    lat0, lon0 = np.full(len(ring), float(center[0])), np.full(len(ring), float(center[1]))
    _, _, dist = WGS84.inv(lon0, lat0, ring[:, 0].copy(), ring[:, 1].copy())
    assert np.max(np.abs(dist - radius)) < 1e-6
    assert shape(circle["geometry"]).contains(Point(center[1], center[0]))


def test_nan_parameters_are_null_not_nan(tmp_path: Path) -> None:
    plan = write_full_plan(tmp_path)
    text = geojson_text(mission_features(read_plan(plan)))
    assert "NaN" not in text
    doc = json.loads(text)
    assert any(f["properties"].get("param4", 0) is None for f in of_kind(doc, "mission_item"))


def test_danger_cells_tile_the_grid_with_their_probability() -> None:
    grid = Grid(nx=6, ny=4, cell_size_m=30.0, origin_lat=-33.9, origin_lon=151.2,
                heading_deg=20.0)
    danger = np.arange(24, dtype=float).reshape(4, 6) / 100.0
    feats = danger_features(grid, danger)
    assert len(feats) == 24
    polys = [Polygon(f.coords) for f in feats]
    assert all(p.is_valid and p.exterior.is_ccw for p in polys)
    georef = georef_for(grid)
    for f, p in zip(feats, polys, strict=True):
        x, y = f.properties["cell"]
        assert f.properties["p_shot"] == danger[y, x]
        lat, lon = georef.cell_center((x, y))
        assert p.contains(Point(lon, lat))
    areas = [p.area for p in polys]
    assert max(areas) / min(areas) - 1 < 1e-3  # equal cells ...
    assert abs(unary_union(polys).area - sum(areas)) / sum(areas) < 1e-9  # ... no overlap


def test_large_grid_keeps_only_cells_above_the_threshold() -> None:
    side = math.isqrt(DANGER_ALL_CELLS_UP_TO) + 1
    grid = Grid(nx=side, ny=side, cell_size_m=10.0, origin_lat=47.0, origin_lon=8.0)
    danger = np.full((side, side), DANGER_MIN_P / 2)
    danger[3, 5] = DANGER_MIN_P
    danger[7, 1] = 0.5
    feats = danger_features(grid, danger)
    assert sorted(tuple(f.properties["cell"]) for f in feats) == [(1, 7), (5, 3)]
    assert len(danger_features(grid, danger, min_p=0.0)) == side * side


@pytest.mark.parametrize("name", ["", "mission"])
def test_output_is_deterministic(tmp_path: Path, name: str) -> None:
    plan = write_full_plan(tmp_path)
    feats = mission_features(read_plan(plan))
    assert geojson_text(feats, name) == geojson_text(mission_features(read_plan(plan)), name)
    assert (json.loads(geojson_text(feats, name)).get("name", "")) == name
