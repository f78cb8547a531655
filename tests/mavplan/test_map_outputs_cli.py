"""`mavplan plan --out` writes plan.geojson; `mavplan convert` writes .geojson and .kml."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import fastkml
import numpy as np
import pytest
from lxml import etree
from shapely.geometry import Point, shape

from mavplan.cli import main
from mission_planner.geodesy import georef_for
from mission_planner.habitat import Belief
from mission_planner.scenario import load_scenario
from mission_planner.wpl_file import read_wpl
from tests.mission_planner.map_helpers import plan_positions, same_ring, write_full_plan

XSD = Path(fastkml.__file__).parent / "schema" / "ogckml22.xsd"


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "out"
    assert main(["plan", "paper", "--w", "0.5", "--out", str(out), "--danger"]) == 0
    return out


@functools.lru_cache(maxsize=8)
def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


def features(path: Path, kind: str, uav: int | None = None) -> list[dict]:
    doc = _doc(path)
    return [f for f in doc["features"] if f["properties"]["kind"] == kind
            and (uav is None or f["properties"].get("uav") == uav)]


def test_plan_geojson_reads_back_as_valid_shapely_geometry(planned: Path) -> None:
    doc = json.loads((planned / "plan.geojson").read_text())
    assert doc["type"] == "FeatureCollection" and doc["features"]
    for f in doc["features"]:
        assert shape(f["geometry"]).is_valid


def test_paths_run_through_the_cell_centres_from_start_to_goal(planned: Path) -> None:
    s = load_scenario("paper")
    plan_doc = json.loads((planned / "plan.json").read_text())
    georef = georef_for(s.grid)
    for u in plan_doc["uavs"]:
        (path,) = features(planned / "plan.geojson", "path", u["id"])
        lats, lons = georef.cell_centers([tuple(c) for c in u["path"]])
        got = np.array(path["geometry"]["coordinates"])
        assert np.max(np.abs(got - np.column_stack([lons, lats]))) < 1e-12
        (start,) = features(planned / "plan.geojson", "start", u["id"])
        (goal,) = features(planned / "plan.geojson", "goal", u["id"])
        assert start["properties"]["cell"] == u["start"] and goal["properties"]["cell"] == u["goal"]
        assert shape(start["geometry"]).contains(Point(got[0]))
        assert shape(goal["geometry"]).contains(Point(got[-1]))


def test_waypoints_and_fences_match_each_uav_plan_to_1e7_degrees(planned: Path) -> None:
    plan_doc = json.loads((planned / "plan.json").read_text())
    fenced = 0
    for u in plan_doc["uavs"]:
        want = plan_positions(planned / f"uav{u['id']}.plan")
        pts = features(planned / "plan.geojson", "mission_item", u["id"])
        got = [(f["geometry"]["coordinates"][1], f["geometry"]["coordinates"][0]) for f in pts]
        assert np.max(np.abs(np.array(got) - np.array(want["items"]))) <= 1e-7
        assert [f["properties"]["seq"] for f in pts] == sorted(f["properties"]["seq"]
                                                              for f in pts)
        rings = [f["geometry"]["coordinates"][0]
                 for f in features(planned / "plan.geojson", "fence_polygon", u["id"])]
        assert len(rings) == len(want["polygons"])
        for ring, poly in zip(rings, want["polygons"], strict=True):
            assert same_ring([tuple(p) for p in ring], poly)
        fenced += len(rings)
    assert fenced > 0  # the paper scenario has intel, so there is a fence to compare


def test_danger_map_holds_every_cell_with_its_probability(planned: Path) -> None:
    s = load_scenario("paper")
    danger = Belief.from_scenario(s).danger()
    cells = features(planned / "plan.geojson", "danger")
    assert len(cells) == s.grid.nx * s.grid.ny
    for f in cells:
        x, y = f["properties"]["cell"]
        assert f["properties"]["p_shot"] == float(danger[y, x])


def test_without_danger_flag_there_is_no_danger_map(tmp_path: Path) -> None:
    assert main(["plan", "small", "--w", "1", "--out", str(tmp_path / "o")]) == 0
    assert not features(tmp_path / "o" / "plan.geojson", "danger")
    assert features(tmp_path / "o" / "plan.geojson", "path")


def test_danger_without_out_is_one_line_exit_2(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "small", "--danger"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mavplan: error: --danger") and "\n" not in err


@pytest.mark.parametrize("ext", [".geojson", ".kml"])
def test_convert_plan_to_map(tmp_path: Path, ext: str,
                             capsys: pytest.CaptureFixture[str]) -> None:
    plan = write_full_plan(tmp_path)
    out = tmp_path / f"m{ext}"
    assert main(["convert", str(plan), str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    want = plan_positions(plan)
    if ext == ".kml":
        schema = etree.XMLSchema(etree.parse(str(XSD)))
        assert schema.validate(etree.parse(str(out))), schema.error_log
        doc = fastkml.kml.KML.parse(str(out)).features[0]
        items = next(f for f in doc.features if f.name == "mission_item").features
        got = [(pm.geometry.coords[0][1], pm.geometry.coords[0][0]) for pm in items]
    else:
        got = [(f["geometry"]["coordinates"][1], f["geometry"]["coordinates"][0])
               for f in features(out, "mission_item")]
    assert np.max(np.abs(np.array(got) - np.array(want["items"]))) <= 1e-7


def test_convert_waypoints_to_geojson(tmp_path: Path) -> None:
    plan = write_full_plan(tmp_path)
    wpl = tmp_path / "m.waypoints"
    assert main(["convert", str(plan), str(wpl)]) == 0
    out = tmp_path / "w.geojson"
    assert main(["convert", str(wpl), str(out)]) == 0
    data = read_wpl(wpl)
    got = [(f["geometry"]["coordinates"][1], f["geometry"]["coordinates"][0])
           for f in features(out, "mission_item")]
    want = [(it.x / 1e7, it.y / 1e7) for it in data.items if it.frame == 3]
    assert got == want
    home = features(out, "home")[0]["geometry"]["coordinates"]
    assert abs(home[1] - data.home[0]) <= 1e-7 and abs(home[0] - data.home[1]) <= 1e-7


def test_convert_to_unknown_extension_is_one_line_and_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = write_full_plan(tmp_path)
    before = set(tmp_path.iterdir())
    assert main(["convert", str(plan), str(tmp_path / "m.gpx")]) == 2
    err = capsys.readouterr().err.strip()
    assert "m.gpx" in err and ".geojson or .kml" in err and "\n" not in err
    assert set(tmp_path.iterdir()) == before


def test_convert_qgc_sample_plan_to_geojson(shared_dir: Path, tmp_path: Path) -> None:
    # QGroundControl's own sample file (reference data beside the clone; skipped without it)
    src = shared_dir / "data" / "qgc" / "qgroundcontrol_sample.plan"
    out = tmp_path / "sample.geojson"
    assert main(["convert", str(src), str(out)]) == 0
    want = plan_positions(src)
    got = [(f["geometry"]["coordinates"][1], f["geometry"]["coordinates"][0])
           for f in features(out, "mission_item")]
    assert np.max(np.abs(np.array(got) - np.array(want["items"]))) <= 1e-7


BIG = """name = "big"
[grid]
nx = 101
ny = 100
cell_size_m = 20.0
origin_lat = 47.0
origin_lon = 8.0
[threat]
n_hostile = 30
[intel]
occupied = [[50, 50]]
[fleet]
altitude_m = 50.0
speed_mps = 10.0
[[fleet.uav]]
id = 1
start = [0, 0]
goal = [90, 90]
"""


def test_danger_map_of_a_large_grid_keeps_the_dangerous_cells(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scen = tmp_path / "big.toml"
    scen.write_text(BIG)
    assert main(["plan", str(scen), "--w", "1", "--out", str(tmp_path / "o"), "--danger"]) == 0
    cells = features(tmp_path / "o" / "plan.geojson", "danger")
    # the 13 cells of the kernel around the known agent; the uniform prior is below 0.01
    assert sorted(tuple(f["properties"]["cell"]) for f in cells) == sorted(
        (50 + dx, 50 + dy) for dx in range(-2, 3) for dy in range(-2, 3)
        if abs(dx) + abs(dy) <= 2)
    assert all(f["properties"]["p_shot"] >= 0.01 for f in cells)
    assert "danger map of 13 of 10100 cells" in capsys.readouterr().err
