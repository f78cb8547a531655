"""QGroundControl .plan: bit-exact round trips, QGC files, and MAVSDK 4.1's own importer."""

from __future__ import annotations

import json
import math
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
from mission_planner.plan_file import make_plan, parse_plan, plan_to_json, read_plan, write_plan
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
