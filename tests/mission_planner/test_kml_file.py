"""KML validated against the OGC KML 2.2 schema and read back with fastkml.

The schema (ogckml22.xsd with its atom and xAL imports) is the copy fastkml ships, so the
validation needs no network.
"""

from __future__ import annotations

from pathlib import Path

import fastkml
import numpy as np
import pytest
from fastkml import kml
from lxml import etree

from mission_planner.kml_file import KML_NS, kml_text, write_kml
from mission_planner.map_features import danger_features, mission_features
from mission_planner.plan_file import read_plan
from mission_planner.scenario import Grid
from tests.mission_planner.map_helpers import plan_positions, same_ring, write_full_plan

XSD = Path(fastkml.__file__).parent / "schema" / "ogckml22.xsd"


@pytest.fixture(scope="module")
def schema() -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(XSD)))


def placemarks(path: Path) -> dict[str, list]:
    """fastkml's view: folder name -> placemarks."""
    doc = kml.KML.parse(str(path)).features[0]
    return {folder.name: list(folder.features) for folder in doc.features}


def write(tmp_path: Path, autopilot: str = "px4") -> tuple[Path, Path]:
    plan = write_full_plan(tmp_path, autopilot)
    out = tmp_path / "m.kml"
    write_kml(out, mission_features(read_plan(plan)), "m")
    return plan, out


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mission_kml_is_valid_ogc_kml_22(tmp_path: Path, schema: etree.XMLSchema,
                                         autopilot: str) -> None:
    _, out = write(tmp_path, autopilot)
    root = etree.parse(str(out))
    assert root.getroot().tag == f"{{{KML_NS}}}kml"
    assert schema.validate(root), schema.error_log


def test_danger_kml_is_valid_ogc_kml_22(schema: etree.XMLSchema) -> None:
    grid = Grid(nx=3, ny=2, cell_size_m=50.0, origin_lat=10.0, origin_lon=-70.0)
    text = kml_text(danger_features(grid, np.linspace(0, 0.9, 6).reshape(2, 3)))
    assert schema.validate(etree.fromstring(text.encode())), schema.error_log


def test_schema_rejects_a_broken_document(schema: etree.XMLSchema) -> None:
    # the check above can fail: an element out of the schema's order is refused
    bad = (f'<kml xmlns="{KML_NS}"><Document><Placemark><Point><coordinates>1,2,0'
           f'</coordinates></Point><name>late</name></Placemark></Document></kml>')
    assert not schema.validate(etree.fromstring(bad.encode()))


def test_points_match_the_plan_to_1e7_degrees(tmp_path: Path) -> None:
    plan, out = write(tmp_path)
    want = plan_positions(plan)
    pms = placemarks(out)
    items = [(pm.geometry.coords[0][1], pm.geometry.coords[0][0]) for pm in pms["mission_item"]]
    assert np.max(np.abs(np.array(items) - np.array(want["items"]))) <= 1e-7
    home = pms["home"][0].geometry.coords[0]
    assert abs(home[0] - want["home"][1]) <= 1e-7 and abs(home[1] - want["home"][0]) <= 1e-7
    rally = [(pm.geometry.coords[0][1], pm.geometry.coords[0][0]) for pm in pms["rally_point"]]
    assert np.max(np.abs(np.array(rally) - np.array(want["rally"]))) <= 1e-7


def test_item_altitudes_are_relative_to_ground(tmp_path: Path) -> None:
    plan, out = write(tmp_path)
    pms = placemarks(out)
    mission = read_plan(plan).mission
    positional = [it for it in mission if it.frame == 3]
    alts = [pm.geometry.coords[0][2] for pm in pms["mission_item"]]
    assert alts == [it.z for it in positional]
    text = out.read_text()
    assert "<altitudeMode>relativeToGround</altitudeMode>" in text


def test_fence_polygons_match_the_plan_and_wind_counter_clockwise(tmp_path: Path) -> None:
    plan, out = write(tmp_path)
    want = plan_positions(plan)
    rings = [list(pm.geometry.exterior.coords) for pm in placemarks(out)["fence_polygon"]]
    assert len(rings) == len(want["polygons"]) >= 2
    for ring, poly in zip(rings, want["polygons"], strict=True):
        lonlat = [(c[0], c[1]) for c in ring]
        assert same_ring(lonlat, poly)
        area = sum(x0 * y1 - x1 * y0
                   for (x0, y0), (x1, y1) in zip(lonlat[:-1], lonlat[1:], strict=True))
        assert area > 0


def test_properties_are_extended_data(tmp_path: Path) -> None:
    _, out = write(tmp_path)
    pm = placemarks(out)["mission_item"][1]
    data = {d.name: d.value for d in pm.extended_data.elements}
    assert data["kind"] == "mission_item" and data["seq"] == "2"
    assert data["command_name"] == "MAV_CMD_NAV_WAYPOINT" and data["command"] == "16"
    assert float(data["param2"]) == 10.0  # acceptance radius: a quarter of the 40 m cell
