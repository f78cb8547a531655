"""QGroundControl .plan: bit-exact round trips, QGC files, and MAVSDK 4.1's own importer."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission_planner.errors import MissionFileError
from mission_planner.geofence import build_fence
from mission_planner.mission_builder import build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.plan_file import (
    make_plan,
    parse_plan,
    plan_to_json,
    read_plan,
    scan_plan,
    write_plan,
)
from tests.mission_planner.test_mission_builder import PATH, make_scenario

OCCUPIED = [(3, 4), (4, 4), (4, 5), (7, 1)]


def built(autopilot: str, ending: str = "land") -> Any:
    s = make_scenario(ending=ending)
    b = build_mission(s, 1, PATH, autopilot)
    fence = build_fence(s, OCCUPIED, inclusion=True)
    return make_plan(b.items, b.home, autopilot, fence, (), 12.5, 12.5)


def mavsdk_items(m: Any) -> MissionItem:
    return MissionItem(seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                       autocontinue=m.autocontinue, param1=m.param1, param2=m.param2,
                       param3=m.param3, param4=m.param4, x=m.x, y=m.y, z=m.z,
                       mission_type=m.mission_type)


@pytest.fixture(scope="module")
def mavsdk_importer() -> Iterator[Any]:
    """MAVSDK's MissionRaw importer for a PX4 (12) or ArduPilot (3) system.

    The importer is a method of the MissionRaw plugin, which needs a System: we make
    one appear by feeding a single HEARTBEAT into a `raw://` connection (no sockets).
    """
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from pymavlink.dialects.v20 import common as mav

    instances: list[Any] = []

    def importer(autopilot_type: int) -> Any:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        instances.append(sdk)
        sdk.add_any_connection("raw://")
        sdk.subscribe_raw_bytes_to_be_sent(lambda _b: None)
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        sdk.pass_received_raw_bytes(enc.heartbeat_encode(2, autopilot_type, 0, 0, 3).pack(enc))
        system = sdk.first_autopilot(5.0)
        assert system is not None
        return MissionRaw(system)

    yield importer
    for sdk in instances:
        sdk.destroy()


def mavsdk_import(importer: Any, path: Path, autopilot_type: int) -> Any:
    data = importer(autopilot_type).import_qgroundcontrol_mission(str(path))
    return ([mavsdk_items(m) for m in data.mission_items],
            [mavsdk_items(m) for m in data.geofence_items],
            [mavsdk_items(m) for m in data.rally_items])


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("ending", ["land", "rtl"])
def test_round_trip_is_identical_and_bit_exact(tmp_path: Path, autopilot: str,
                                               ending: str) -> None:
    data = built(autopilot, ending)
    p1, p2 = tmp_path / "a.plan", tmp_path / "b.plan"
    write_plan(p1, data)
    back = read_plan(p1)
    assert back.mission == data.mission
    assert back.fence == data.fence
    assert back.rally == [] and back.home == data.home
    write_plan(p2, back)
    assert p2.read_bytes() == p1.read_bytes()


def test_document_structure(tmp_path: Path) -> None:
    data = built("px4")
    doc = json.loads(plan_to_json(data))
    assert (doc["fileType"], doc["version"]) == ("Plan", 1)
    assert doc["mission"]["version"] == 2 and doc["mission"]["firmwareType"] == 12
    assert doc["geoFence"]["version"] == 2 and doc["rallyPoints"] == {"version": 2, "points": []}
    assert doc["mission"]["plannedHomePosition"] == list(data.home)
    items = doc["mission"]["items"]
    assert len(items) == len(data.mission)
    for d in items:
        assert d["type"] == "SimpleItem" and len(d["params"]) == 7
    assert items[0]["params"][3] is None  # NaN yaw
    assert [p["inclusion"] for p in doc["geoFence"]["polygons"]] == [True, False, False]


def test_ardupilot_home_lives_in_planned_home_position() -> None:
    data = built("ardupilot")
    doc = json.loads(plan_to_json(data))
    assert doc["mission"]["firmwareType"] == 3
    assert len(doc["mission"]["items"]) == len(data.mission) - 1
    assert doc["mission"]["items"][0]["command"] == 22


def test_mavsdk_importer_reads_our_px4_plan_identically(tmp_path: Path,
                                                        mavsdk_importer: Any) -> None:
    data = built("px4")
    path = tmp_path / "uav1.plan"
    write_plan(path, data)
    mission, fence, rally = mavsdk_import(mavsdk_importer, path, 12)
    assert mission == data.mission
    assert fence == data.fence
    assert rally == []


def test_mavsdk_importer_reads_our_ardupilot_plan(tmp_path: Path, mavsdk_importer: Any) -> None:
    """MAVSDK inserts its own home item for ArduPilot: frame 5 (superseded GLOBAL_INT) where
    we use 0, and it marks the first real item current where we mark seq 0 (ArduPilot
    ignores both). Everything else must be identical."""
    data = built("ardupilot")
    path = tmp_path / "uav1.plan"
    write_plan(path, data)
    mission, fence, _ = mavsdk_import(mavsdk_importer, path, 3)
    assert len(mission) == len(data.mission)
    ours_home, their_home = data.mission[0], mission[0]
    assert their_home.frame == 5 and ours_home.frame == 0
    assert replace(their_home, frame=0, current=1) == ours_home
    assert [m.current for m in mission] == [0, 1] + [0] * (len(mission) - 2)
    assert [replace(m, current=0) for m in mission[1:]] == data.mission[1:]
    assert fence == data.fence


def test_qgc_sample_reads_like_mavsdk(shared_file: Any, mavsdk_importer: Any) -> None:
    path = shared_file("data/qgc/qgroundcontrol_sample.plan")
    ours = read_plan(path)
    mission, fence, rally = mavsdk_import(mavsdk_importer, path, 12)
    assert len(ours.mission) == 6
    assert ours.mission == mission
    assert ours.fence == fence == [] and ours.rally == rally == []
    assert math.isnan(ours.mission[0].param4)
    assert ours.mission[1].x == 473977711  # 47.39777106 rounded to degE7
    assert ours.home == (47.3977507, 8.5456075, 488.93101752001763)


def test_qgc_survey_is_refused_naming_the_complex_item(shared_file: Any) -> None:
    path = shared_file("data/qgc/qgroundcontrol_sample_with_survey.plan")
    with pytest.raises(MissionFileError) as exc:
        read_plan(path)
    msg = str(exc.value)
    assert str(path) in msg
    assert "ComplexItem" in msg and "'survey'" in msg
    assert "items[1]" in msg


def minimal_plan(items: list[dict[str, Any]], fw: int = 12) -> dict[str, Any]:
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": fw, "vehicleType": 2,
                        "cruiseSpeed": 15, "hoverSpeed": 5,
                        "plannedHomePosition": [47.0, 8.0, 400.0], "items": items},
            "geoFence": {"version": 2, "polygons": [], "circles": []},
            "rallyPoints": {"version": 2, "points": [[47.1, 8.1, 30]]}}


def wp(jid: int) -> dict[str, Any]:
    return {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
            "doJumpId": jid, "params": [0, 0, 0, None, 47.0 + jid / 1000, 8.0, 50]}


def test_do_jump_target_is_converted_between_jump_id_and_seq() -> None:
    jump = {"type": "SimpleItem", "command": 177, "frame": 2, "autoContinue": True,
            "doJumpId": 3, "params": [2, 1, 0, 0, 0, 0, 0]}
    text = json.dumps(minimal_plan([wp(1), wp(2), jump]))
    px4 = parse_plan(text, "j.plan")
    assert px4.mission[2].param1 == 1.0  # doJumpId 2 is seq 1
    ardu = parse_plan(text, "j.plan", autopilot="ardupilot")
    assert ardu.mission[3].param1 == 2.0  # after the home item
    again = json.loads(plan_to_json(px4))
    assert again["mission"]["items"][2]["params"][0] == 2


def test_rally_points_and_circles_are_read() -> None:
    doc = minimal_plan([wp(1)])
    doc["geoFence"]["circles"] = [{"inclusion": False, "version": 1,
                                   "circle": {"center": [47.2, 8.2], "radius": 12.5}}]
    data = parse_plan(json.dumps(doc), "c.plan")
    (circle,) = data.fence
    assert (circle.command, circle.param1, circle.frame, circle.current) == (5004, 12.5, 0, 1)
    (rally,) = data.rally
    assert (rally.command, rally.frame, rally.mission_type, rally.z) == (5100, 3, 2, 30.0)


@pytest.mark.parametrize("mutate,where", [
    (lambda d: d.pop("geoFence"), "geoFence"),
    (lambda d: d["mission"].update(version=1), "mission.version"),
    (lambda d: d["mission"]["items"][0].update(params=[0, 0, 0]), "mission.items[0].params"),
    (lambda d: d["mission"]["items"][0].update(command="x"), "mission.items[0].command"),
    (lambda d: d.update(fileType="Mission"), "fileType"),
])
def test_bad_files_name_the_field(mutate: Any, where: str) -> None:
    doc = minimal_plan([wp(1)])
    mutate(doc)
    with pytest.raises(MissionFileError) as exc:
        parse_plan(json.dumps(doc), "bad.plan")
    assert str(exc.value).startswith("bad.plan: ") and where in str(exc.value)


def test_invalid_json_names_the_line() -> None:
    with pytest.raises(MissionFileError, match=r"bad.plan: line 3 column"):
        parse_plan('{\n"fileType": "Plan",\n oops}', "bad.plan")


# --------------------------------------------------------------------------- property tests


F32 = st.floats(width=32, allow_nan=True, allow_infinity=False)


@st.composite
def mission_items(draw: st.DrawFn) -> list[MissionItem]:
    n = draw(st.integers(1, 12))
    items = []
    for i in range(n):
        frame = draw(st.sampled_from([0, 2, 3, 5, 6]))
        if frame == 2:
            x = draw(st.integers(-2**31, 2**31 - 1))
            y = draw(st.integers(-2**31, 2**31 - 1))
            cmd = draw(st.sampled_from([20, 178, 189, 2000]))
        else:
            x = draw(st.integers(-900_000_000, 900_000_000))
            y = draw(st.integers(-1_800_000_000, 1_800_000_000))
            cmd = draw(st.sampled_from([16, 17, 19, 21, 22]))
        items.append(MissionItem(seq=i, frame=frame, command=cmd, current=int(i == 0),
                                 autocontinue=draw(st.integers(0, 1)), param1=draw(F32),
                                 param2=draw(F32), param3=draw(F32), param4=draw(F32),
                                 x=x, y=y, z=draw(F32)))
    return items


@settings(max_examples=60, deadline=None)
@given(items=mission_items(),
       home=st.tuples(st.floats(-89, 89), st.floats(-180, 180), st.floats(-500, 9000)))
def test_any_px4_mission_round_trips_bit_exact(items: list[MissionItem],
                                               home: tuple[float, float, float]) -> None:
    text = plan_to_json(make_plan(items, home, "px4"))
    back = parse_plan(text, "p.plan")
    assert back.mission == items and back.home == home
    assert plan_to_json(back) == text


# --------------------------------------------------------------------------- exact content


def item(seq: int, command: int = 16, frame: int = 3, mission_type: int = 0,
         **kw: Any) -> MissionItem:
    values: dict[str, Any] = dict(current=int(seq == 0), autocontinue=1, param1=0.0,
                                  param2=0.0, param3=0.0, param4=0.0, x=471000000,
                                  y=81000000, z=20.0)
    values.update(kw)
    return MissionItem(seq=seq, frame=frame, command=command, mission_type=mission_type,
                       **values)


def test_document_written_field_by_field() -> None:
    nan = float("nan")
    mission = [item(0, 22, param4=nan, x=473985642, y=-85461928, z=60.5),
               item(1, 178, frame=2, param1=1.0, param2=12.25, param3=-1.0, x=7, y=-3, z=0.0),
               item(2, 16, frame=6, autocontinue=0, param2=1e20, x=470000000, y=80000000),
               item(3, 16, frame=10, z=5.0), item(4, 16, frame=0, z=400.0),
               item(5, 177, frame=2, param1=2.0, param2=3.0, x=0, y=0, z=0.0)]
    fence = [item(i, 5002, frame=0, mission_type=1, param1=3.0, x=470000000 + i, y=80000000)
             for i in range(3)]
    fence += [item(3, 5003, frame=0, mission_type=1, param1=25.5, x=471000000, y=81000000),
              item(4, 5004, frame=0, mission_type=1, param1=10.0, x=472000000, y=82000000),
              item(5, 5000, frame=3, mission_type=1, x=473000000, y=83000000, z=35.0)]
    rally = [item(0, 5100, mission_type=2, x=474000000, y=84000000, z=30.0)]
    data = make_plan(mission, (47.25, -8.5, 412.5), "px4", fence, rally, 12.5, 4)
    doc = json.loads(plan_to_json(data))

    def simple(cmd: int, frame: int, jid: int, params: list[Any], ac: bool = True,
               mode: int | None = None) -> dict[str, Any]:
        d = {"type": "SimpleItem", "command": cmd, "frame": frame, "autoContinue": ac,
             "doJumpId": jid, "params": params}
        if mode is not None:
            d.update({"AMSLAltAboveTerrain": None, "Altitude": params[6], "AltitudeMode": mode})
        return d

    assert doc == {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {
            "version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 12.5,
            "hoverSpeed": 4, "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [47.25, -8.5, 412.5],
            "items": [
                simple(22, 3, 1, [0, 0, 0, None, 47.3985642, -8.5461928, 60.5], mode=1),
                simple(178, 2, 2, [1, 12.25, -1, 0, 7, -3, 0]),
                simple(16, 6, 3, [0, 1e20, 0, 0, 47, 8, 20], ac=False, mode=1),
                simple(16, 10, 4, [0, 0, 0, 0, 47.1, 8.1, 5], mode=4),
                simple(16, 0, 5, [0, 0, 0, 0, 47.1, 8.1, 400], mode=2),
                simple(177, 2, 6, [3, 3, 0, 0, 0, 0, 0]),   # seq 2 is doJumpId 3
            ]},
        "geoFence": {
            "version": 2,
            "polygons": [{"inclusion": False, "version": 1,
                          "polygon": [[47, 8], [47.0000001, 8], [47.0000002, 8]]}],
            "circles": [
                {"inclusion": True, "version": 1,
                 "circle": {"center": [47.1, 8.1], "radius": 25.5}},
                {"inclusion": False, "version": 1,
                 "circle": {"center": [47.2, 8.2], "radius": 10}}],
            "breachReturn": [47.3, 8.3, 35]},
        "rallyPoints": {"version": 2, "points": [[47.4, 8.4, 30]]},
    }
    text = plan_to_json(data)
    assert text.startswith('{\n    "fileType": "Plan",\n') and text.endswith("}\n")


def test_ardupilot_jump_targets_skip_the_home_item() -> None:
    mission = [item(0, frame=0), item(1, 22, current=0), item(2),
               item(3, 177, frame=2, current=0, param1=2.0, x=0, y=0, z=0.0)]
    doc = json.loads(plan_to_json(make_plan(mission, (47.0, 8.0, 0.0), "ardupilot")))
    items = doc["mission"]["items"]
    assert doc["mission"]["firmwareType"] == 3
    assert [d["doJumpId"] for d in items] == [1, 2, 3]
    assert items[2]["params"][0] == 2          # seq 2 is the second written item
    empty = json.loads(plan_to_json(make_plan([], (47.0, 8.0, 0.0), "ardupilot")))
    assert empty["mission"]["items"] == []


@pytest.mark.parametrize("data,message", [
    (make_plan([item(0), item(1, z=float("inf"))], (47.0, 8.0, 0.0)),
     "o.plan: item 1: cannot write an infinite value (inf) into a .plan"),
    (make_plan([item(0, frame=0), item(1, 22, param2=float("-inf"))], (47.0, 8.0, 0.0),
               "ardupilot"),
     "o.plan: item 1: cannot write an infinite value (-inf) into a .plan"),
    (make_plan([item(0)], (47.0, 8.0, float("inf"))),
     "o.plan: cannot write an infinite value (inf) into a .plan"),
    (make_plan([item(0)], (47.0, 8.0, 0.0),
               fence=[item(i, 5001, frame=0, mission_type=1, param1=4.0) for i in range(3)]),
     "o.plan: fence item 0: polygon of 4 vertices is inconsistent (run mavplan check)"),
    (make_plan([item(0)], (47.0, 8.0, 0.0),
               fence=[item(i, 5001, frame=0, mission_type=1, param1=2.0) for i in range(2)]),
     "o.plan: fence item 0: polygon of 2 vertices is inconsistent (run mavplan check)"),
    (make_plan([item(0)], (47.0, 8.0, 0.0),
               fence=[item(0, 5001, frame=0, mission_type=1, param1=3.0),
                      item(1, 5001, frame=0, mission_type=1, param1=3.0),
                      item(2, 5002, frame=0, mission_type=1, param1=3.0)]),
     "o.plan: fence item 0: polygon of 3 vertices is inconsistent (run mavplan check)"),
    (make_plan([item(0)], (47.0, 8.0, 0.0), fence=[item(0, 16, frame=0, mission_type=1)]),
     "o.plan: fence item 0: command 16 is not a fence item"),
])
def test_unwritable_plans_name_file_and_item(data: Any, message: str) -> None:
    with pytest.raises(MissionFileError) as exc:
        plan_to_json(data, "o.plan")
    assert str(exc.value) == message


def test_polygon_count_is_rounded_when_written() -> None:
    fence = [item(i, 5001, frame=0, mission_type=1, param1=2.6) for i in range(3)]
    doc = json.loads(plan_to_json(make_plan([item(0)], (47.0, 8.0, 0.0), fence=fence)))
    assert len(doc["geoFence"]["polygons"][0]["polygon"]) == 3


def test_write_plan_is_atomic_and_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "m.plan"
    path.write_text("old\n")
    bad = make_plan([item(0, z=float("nan")), item(1, param1=float("inf"))], (47.0, 8.0, 0.0))
    with pytest.raises(MissionFileError, match=rf"^{path}: item 1: cannot write"):
        write_plan(path, bad)
    assert path.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["m.plan"]
    good = make_plan([item(0)], (47.0, 8.0, 0.0))
    write_plan(path, good)
    assert path.read_text() == plan_to_json(good)
    assert read_plan(path) == good


def test_read_plan_names_a_missing_file_and_overrides_the_autopilot(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match=rf"^{tmp_path}/no.plan: cannot read: "):
        read_plan(tmp_path / "no.plan")
    path = tmp_path / "p.plan"
    path.write_text(json.dumps(minimal_plan([wp(1)])))
    ardu = read_plan(path, "ardupilot")
    assert ardu.autopilot == "ardupilot" and len(ardu.mission) == 2
    assert ardu.mission[0] == replace(item(0, frame=0, x=470000000, y=80000000, z=400.0))
    assert read_plan(path).autopilot == "px4" and len(read_plan(path).mission) == 1


def test_read_values_and_defaults() -> None:
    d = {"type": "SimpleItem", "command": 16, "frame": 2,
         "params": [1.5, None, 0, 0, 12.6, -3.4, 7]}
    doc = minimal_plan([d])
    del doc["mission"]["cruiseSpeed"], doc["mission"]["hoverSpeed"]
    del doc["mission"]["vehicleType"], doc["mission"]["firmwareType"]
    data = parse_plan(json.dumps(doc))
    (m,) = data.mission
    assert m == item(0, 16, frame=2, param1=1.5, param2=float("nan"), x=13, y=-3, z=7.0)
    assert (data.firmware_type, data.vehicle_type, data.cruise_speed, data.hover_speed) == (
        12, 2, 15.0, 5.0)
    assert data.home == (47.0, 8.0, 400.0)
    (r,) = data.rally
    assert r == item(0, 5100, mission_type=2, current=1, autocontinue=0, x=471000000,
                     y=81000000, z=30.0)


def test_fence_read_item_by_item() -> None:
    doc = minimal_plan([wp(1)])
    doc["geoFence"] = {"version": 2,
                       "polygons": [{"inclusion": False, "version": 1,
                                     "polygon": [[47, 8], [47.1, 8], [47.1, 8.1]]}],
                       "circles": [{"version": 1, "circle": {"center": [47.2, 8.2],
                                                             "radius": 5}}],
                       "breachReturn": [47.3, 8.3, 40]}
    scan = scan_plan(json.dumps(doc), "f.plan")
    assert scan.defects == []
    assert scan.fence_where == ["geoFence.polygons[0].polygon[0]",
                                "geoFence.polygons[0].polygon[1]",
                                "geoFence.polygons[0].polygon[2]", "geoFence.circles[0]",
                                "geoFence.breachReturn"]
    assert scan.rally_where == ["rallyPoints.points[0]"]

    def f(seq: int, cmd: int, x: int, y: int, p1: float, z: float = 0.0,
          frame: int = 0) -> MissionItem:
        return item(seq, cmd, frame=frame, mission_type=1, autocontinue=0, param1=p1, x=x,
                    y=y, z=z)

    assert scan.data.fence == [f(0, 5002, 470000000, 80000000, 3.0),
                               f(1, 5002, 471000000, 80000000, 3.0),
                               f(2, 5002, 471000000, 81000000, 3.0),
                               f(3, 5003, 472000000, 82000000, 5.0),
                               f(4, 5000, 473000000, 83000000, 0.0, 40.0, 3)]


def test_scan_records_every_bad_value_with_its_place() -> None:
    bad_item = {"type": "SimpleItem", "command": 1.5, "frame": "x", "autoContinue": 1,
                "doJumpId": "j", "params": [0, "p", 0, 0, 1e30, 8.0, 50]}
    doc = minimal_plan([wp(1), bad_item, {"type": "ComplexItem", "complexItemType": "survey"},
                        {}, {"type": "Other"}, {"type": "SimpleItem", "command": 16,
                                                "params": [0] * 6}])
    doc["mission"]["items"][3] = 7  # not an object
    doc["mission"]["firmwareType"] = "px"
    doc["mission"]["plannedHomePosition"] = [95.0, 8.0, 1.0]
    doc["mission"]["cruiseSpeed"] = True
    doc["geoFence"] = {"version": 2, "polygons": [{"polygon": [[1, 2]]}, {"polygon": [
        [47, 8], [47, 200], [47.1, 8.1]]}], "circles": [{"circle": 3}, {"circle": {
            "center": [47, 8], "radius": "r"}}], "breachReturn": [47, 8]}
    doc["rallyPoints"]["points"] = [[47, 8], [47.1, 8.1, 30]]
    scan = scan_plan(json.dumps(doc), "s.plan")
    got = [(d.lst, d.index, d.field, str(d)) for d in scan.defects]
    assert got == [
        ("plan", 0, "*", "mission.firmwareType: must be an integer, got 'px'"),
        ("home", 0, "position",
         "mission.plannedHomePosition: latitude/longitude out of range: [95.0, 8.0, 1.0]"),
        ("mission", 1, "command", "mission.items[1].command: must be an integer, got 1.5"),
        ("mission", 1, "frame", "mission.items[1].frame: must be an integer, got 'x'"),
        ("mission", 1, "param2", "mission.items[1].params[1]: must be a number, got 'p'"),
        ("mission", 1, "autocontinue",
         "mission.items[1].autoContinue: must be true or false, got 1"),
        ("mission", 1, "*", "mission.items[1].doJumpId: must be an integer, got 'j'"),
        ("mission", 1, "x",
         "mission.items[1].params[4]: latitude out of range: 1e+30"),
        ("mission", 2, "*", "mission.items[2]: ComplexItem 'survey' is not supported; only "
                            "SimpleItems can be read (convert it to waypoints in "
                            "QGroundControl first)"),
        ("mission", 3, "*", "mission.items[3]: must be an object"),
        ("mission", 4, "*", "mission.items[4].type: must be \"SimpleItem\", got 'Other'"),
        ("mission", 5, "frame", "mission.items[5].frame: must be an integer, got None"),
        ("mission", 5, "*", "mission.items[5].params: must be a list of 7 numbers, got "
                            "[0, 0, 0, 0, 0, 0]"),
        ("fence", 0, "*", "geoFence.polygons[0].polygon: must list at least 3 [lat, lon] "
                          "vertices"),
        ("fence", 1, "position",
         "geoFence.polygons[1].polygon[1]: latitude/longitude out of range: [47, 200]"),
        ("fence", 3, "*", "geoFence.circles[0].circle: missing or not an object"),
        ("fence", 3, "param1", "geoFence.circles[1].circle.radius: must be a number, got 'r'"),
        ("fence", 4, "position",
         "geoFence.breachReturn: must be a list of 3 numbers, got [47, 8]"),
        ("rally", 0, "position", "rallyPoints.points[0]: must be a list of 3 numbers, got "
                                 "[47, 8]"),
        ("plan", 0, "*", "mission.cruiseSpeed: must be a number, got True"),
    ]
    data = scan.data
    assert data.home == (0.0, 0.0, 0.0) and data.firmware_type == 12
    assert data.cruise_speed == 15.0 and data.hover_speed == 5.0
    neutral = item(0, 0, current=0, x=0, y=0, z=0.0)
    assert data.mission[1] == replace(neutral, seq=1, frame=3, x=0, y=80000000, z=50.0)
    assert data.mission[2:5] == [replace(neutral, seq=i) for i in range(2, 5)]
    assert data.mission[5] == replace(neutral, seq=5, command=16)
    assert [(m.x, m.y, m.param1) for m in data.fence] == [
        (470000000, 80000000, 3.0), (0, 0, 3.0), (471000000, 81000000, 3.0),
        (470000000, 80000000, 1.0), (0, 0, 0.0)]
    assert [(r.x, r.y, r.z) for r in data.rally] == [(0, 0, 0.0), (471000000, 81000000, 30.0)]


@pytest.mark.parametrize("change,message", [
    (lambda d: d.update(version=2), "p.plan: version: must be 1, got 2"),
    (lambda d: d.pop("mission"), "p.plan: mission: missing or not an object"),
    (lambda d: d["mission"].pop("items"), "p.plan: mission.items: missing or not a list"),
    (lambda d: d["mission"].update(plannedHomePosition=[47, 8]),
     "p.plan: mission.plannedHomePosition: must be [lat, lon, alt]"),
    (lambda d: d["mission"].update(plannedHomePosition=[47, -181, 0]),
     "p.plan: mission.plannedHomePosition: latitude/longitude out of range: [47, -181, 0]"),
    (lambda d: d["mission"].update(plannedHomePosition=[47, 8, None]),
     "p.plan: mission.plannedHomePosition[2]: must be a number, got None"),
    (lambda d: d["mission"].update(vehicleType=2**31),
     "p.plan: mission.vehicleType: out of range: 2147483648"),
    (lambda d: d["mission"].update(vehicleType=-2**31 - 1),
     "p.plan: mission.vehicleType: out of range: -2147483649"),
    (lambda d: d["mission"].update(hoverSpeed="s" * 70),
     "p.plan: mission.hoverSpeed: must be a number, got '" + "s" * 56 + "..."),
    (lambda d: d["geoFence"].update(version=1), "p.plan: geoFence.version: must be 2, got 1"),
    (lambda d: d["geoFence"].update(polygons={}), "p.plan: geoFence.polygons: must be a list"),
    (lambda d: d["geoFence"].update(circles=3), "p.plan: geoFence.circles: must be a list"),
    (lambda d: d["rallyPoints"].update(version=None),
     "p.plan: rallyPoints.version: must be 2, got None"),
    (lambda d: d.pop("rallyPoints"), "p.plan: rallyPoints: missing or not an object"),
    (lambda d: d["rallyPoints"].update(points={}), "p.plan: rallyPoints.points: must be a list"),
    (lambda d: d["mission"]["items"].append(
        {"type": "ComplexItem", "complexItemType": "CorridorScan"}),
     "p.plan: mission.items[1] (item 1): ComplexItem 'CorridorScan' is not supported"),
    (lambda d: d["mission"]["items"].append({"type": "ComplexItem"}),
     "p.plan: mission.items[1] (item 1): ComplexItem 'unknown' is not supported"),
    (lambda d: d["mission"]["items"].append(
        {"type": "SimpleItem", "command": 177, "frame": 2, "params": [9, 0, 0, 0, 0, 0, 0]}),
     "p.plan: mission.items[1].params[0]: DO_JUMP target doJumpId 9 does not exist"),
    (lambda d: d["mission"]["items"][0]["params"].__setitem__(5, 2e30),
     "p.plan: mission.items[0].params[5]: longitude out of range: 2e+30"),
])
def test_strict_messages_in_full(change: Any, message: str) -> None:
    doc = minimal_plan([wp(1)])
    change(doc)
    with pytest.raises(MissionFileError) as exc:
        parse_plan(json.dumps(doc), "p.plan")
    assert str(exc.value).startswith(message)


def test_not_a_plan() -> None:
    for text, message in [("[]", "p.plan: top level: must be a JSON object"),
                          ("[" * 100000, "p.plan: not a .plan: JSON nested too deeply"),
                          ('{"fileType": "Plan"}', "p.plan: version: must be 1, got None")]:
        with pytest.raises(MissionFileError) as exc:
            parse_plan(text, "p.plan")
        assert str(exc.value) == message


def test_atomic_write_goes_through_a_hidden_temp_file_beside_the_target(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    from mission_planner import plan_file

    moves: list[tuple[Path, Path]] = []
    real = os.replace

    def replace_(src: str, dst: Path) -> None:
        moves.append((Path(src), Path(dst)))
        real(src, dst)

    monkeypatch.setattr(plan_file.os, "replace", replace_)
    target = tmp_path / "m.plan"
    plan_file.atomic_write_text(target, "a\nb\n")
    ((src, dst),) = moves
    assert dst == target and src.parent == tmp_path
    assert src.name.startswith(".m.plan.") and src.name.endswith(".tmp")
    assert target.read_bytes() == b"a\nb\n"


def test_atomic_write_failure_removes_the_temp_file(tmp_path: Path) -> None:
    from mission_planner.plan_file import atomic_write_text

    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(tmp_path / "m.plan", "bad \ud800")
    assert list(tmp_path.iterdir()) == []


def test_lists_may_be_left_out() -> None:
    doc = minimal_plan([wp(1)])
    doc["geoFence"] = {"version": 2}
    doc["rallyPoints"] = {"version": 2}
    scan = scan_plan(json.dumps(doc), "p.plan")
    assert scan.defects == [] and scan.data.fence == [] and scan.data.rally == []


def test_scan_places_list_level_defects() -> None:
    doc = minimal_plan([wp(1)])
    doc["geoFence"]["polygons"] = {}
    doc["geoFence"]["circles"] = [5]
    doc["rallyPoints"] = {"version": 3, "points": []}
    scan = scan_plan(json.dumps(doc), "p.plan")
    assert [(d.lst, d.index, d.field, str(d)) for d in scan.defects] == [
        ("fence", 0, "*", "geoFence.polygons: must be a list"),
        ("fence", 0, "*", "geoFence.circles[0].circle: missing or not an object"),
        ("plan", 0, "*", "rallyPoints.version: must be 2, got 3"),
    ]
    doc["geoFence"]["polygons"] = [5]
    doc["geoFence"]["circles"] = {}
    doc["rallyPoints"] = {"version": 2, "points": 5}
    scan = scan_plan(json.dumps(doc), "p.plan")
    assert [(d.lst, d.index, d.field, str(d)) for d in scan.defects] == [
        ("fence", 0, "*", "geoFence.polygons[0].polygon: must list at least 3 [lat, lon] "
                          "vertices"),
        ("fence", 0, "*", "geoFence.circles: must be a list"),
        ("plan", 0, "*", "rallyPoints.points: must be a list"),
    ]


def test_inclusion_is_the_default_and_a_bad_center_is_named() -> None:
    doc = minimal_plan([wp(1)])
    doc["geoFence"]["polygons"] = [{"version": 1, "polygon": [[47, 8], [47.1, 8], [47, 8.1]]}]
    doc["geoFence"]["circles"] = [{"version": 1, "circle": {"center": [47, 8], "radius": 3}},
                                  {"version": 1, "circle": {"center": [47], "radius": 3}}]
    scan = scan_plan(json.dumps(doc), "p.plan")
    assert [f.command for f in scan.data.fence] == [5001, 5001, 5001, 5003, 5003]
    assert [(d.lst, d.index, d.field, str(d)) for d in scan.defects] == [
        ("fence", 4, "position",
         "geoFence.circles[1].circle.center: must be a list of 2 numbers, got [47]")]


def test_limits_are_inclusive() -> None:
    doc = minimal_plan([{"type": "SimpleItem", "command": 178, "frame": 2, "doJumpId": 1,
                         "params": [0, 0, 0, 0, 2**31 - 1, -2**31, 0]}])
    doc["mission"]["plannedHomePosition"] = [90, -180, 0]
    doc["mission"]["vehicleType"] = -2**31
    doc["rallyPoints"]["points"] = [[-90, 180, 5]]
    data = parse_plan(json.dumps(doc), "p.plan")
    assert data.home == (90.0, -180.0, 0.0) and data.vehicle_type == -2**31
    assert (data.mission[0].x, data.mission[0].y) == (2**31 - 1, -2**31)
    assert (data.rally[0].x, data.rally[0].y) == (-900000000, 1800000000)
    for value, name in [(2**31, "latitude"), (-2**31 - 1, "latitude")]:
        doc["mission"]["items"][0]["params"][4] = value
        with pytest.raises(MissionFileError,
                           match=rf"params\[4\]: {name} out of range: {float(value)!r}"):
            parse_plan(json.dumps(doc), "p.plan")


def test_null_latitude_is_zero_and_longitude_still_read() -> None:
    d = {"type": "SimpleItem", "command": 16, "frame": 3, "doJumpId": 1,
         "params": [0, 0, 0, 0, None, 8.5, 10]}
    (m,) = parse_plan(json.dumps(minimal_plan([d]))).mission
    assert (m.x, m.y) == (0, 85000000)


def test_an_item_without_a_jump_id_is_no_jump_target() -> None:
    jump = {"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 2,
            "params": [1, 1, 0, 0, 0, 0, 0]}
    for first in ({**wp(1), "doJumpId": None}, {**wp(1), "doJumpId": "j"}):
        scan = scan_plan(json.dumps(minimal_plan([first, jump])), "p.plan")
        assert [str(d) for d in scan.defects][-1] == (
            "mission.items[1].params[0]: DO_JUMP target doJumpId 1 does not exist")


def test_parse_messages_without_a_file_name_say_plan() -> None:
    with pytest.raises(MissionFileError, match=r"^<plan>: top level: must be a JSON object$"):
        parse_plan("[]")


@pytest.mark.parametrize("home", [[90.000001, 0, 0], [-90.000001, 0, 0], [91, 0, 0],
                                  [-91, 0, 0], [0, 180.000001, 0], [0, -180.000001, 0],
                                  [0, 181, 0], [0, -181, 0]])
def test_home_one_past_each_limit_is_refused(home: list[float]) -> None:
    doc = minimal_plan([wp(1)])
    doc["mission"]["plannedHomePosition"] = home
    with pytest.raises(MissionFileError,
                       match=r"mission\.plannedHomePosition: latitude/longitude out of "
                             r"range: \[" + re.escape(", ".join(map(repr, home))) + r"\]$"):
        parse_plan(json.dumps(doc), "p.plan")


@pytest.mark.parametrize(("file_type", "shown"), [
    ("Mission", "'Mission'"),
    ("x" * 58, "'" + "x" * 58 + "'"),                 # a repr of 60 characters: whole
    ("x" * 59, "'" + "x" * 56 + "..."),               # 61: cut to 57 and "..."
])
def test_file_type_message_quotes_the_value_cut_to_one_line(file_type: str,
                                                             shown: str) -> None:
    doc = minimal_plan([wp(1)])
    doc["fileType"] = file_type
    with pytest.raises(MissionFileError) as exc:
        parse_plan(json.dumps(doc), "bad.plan")
    assert str(exc.value) == f'bad.plan: fileType: must be "Plan", got {shown}'


def test_the_autopilot_asked_for_overrides_the_files_firmware_type() -> None:
    text = json.dumps(minimal_plan([wp(1)], fw=3))
    assert parse_plan(text, "p.plan").firmware_type == 3
    assert parse_plan(text, "p.plan", "px4").firmware_type == 12
    assert scan_plan(text, "p.plan", "px4").data.firmware_type == 12
    assert parse_plan(json.dumps(minimal_plan([wp(1)])), "p.plan", "ardupilot").firmware_type == 3
    assert make_plan([], (47.0, 8.0, 0.0), "px4").firmware_type == 12
    assert make_plan([], (47.0, 8.0, 0.0), "ardupilot").firmware_type == 3


def test_a_jump_to_a_missing_id_is_a_defect_of_its_item_in_both_flavours() -> None:
    jump = {"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 3,
            "params": [9, 1, 0, 0, 0, 0, 0]}
    for fw in (12, 3):  # ArduPilot's home row is no item of the file
        scan = scan_plan(json.dumps(minimal_plan([wp(1), wp(2), jump], fw=fw)), "p.plan")
        assert [(d.lst, d.index, d.field, str(d)) for d in scan.defects] == [
            ("mission", 2, "param1",
             "mission.items[2].params[0]: DO_JUMP target doJumpId 9 does not exist")]


def test_a_geofence_that_is_no_object_is_a_plan_defect() -> None:
    doc = minimal_plan([wp(1)])
    doc["geoFence"] = 5
    scan = scan_plan(json.dumps(doc), "p.plan")
    assert [(d.lst, d.index, d.field, str(d)) for d in scan.defects] == [
        ("plan", 0, "*", "geoFence: missing or not an object")]
    assert scan.data.fence == [] and len(scan.data.mission) == 1


def test_scan_and_read_messages_name_their_source(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match=r"^<plan>: top level: must be a JSON object$"):
        scan_plan("[]")
    with pytest.raises(MissionFileError, match=r"^s\.plan: top level: must be a JSON object$"):
        scan_plan("[]", "s.plan")
    bad = tmp_path / "bad.plan"
    bad.write_text("[]", "utf-8")
    with pytest.raises(MissionFileError) as exc:
        read_plan(bad)
    assert str(exc.value) == f"{bad}: top level: must be a JSON object"
