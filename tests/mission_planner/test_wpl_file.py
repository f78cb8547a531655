"""QGC WPL 110: layout, bit-exact round trips, and pymavlink's mavwp as a second reader."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission_planner.errors import MissionFileError
from mission_planner.geofence import build_fence
from mission_planner.mission_builder import MissionBuild, build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.wpl_file import format_wpl, parse_wpl, read_wpl, write_wpl
from tests.mission_planner.test_mission_builder import PATH, make_scenario
from tests.mission_planner.test_plan_file import mission_items


def build(autopilot: str) -> MissionBuild:
    return build_mission(make_scenario(), 1, PATH, autopilot)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mission_round_trip_is_identical_and_bit_exact(tmp_path: Path, autopilot: str) -> None:
    b = build(autopilot)
    p1, p2 = tmp_path / "a.waypoints", tmp_path / "b.waypoints"
    write_wpl(p1, b.items, b.home, autopilot)
    back = read_wpl(p1, autopilot)
    assert back.items == b.items
    write_wpl(p2, back.items, back.home, autopilot)
    assert p2.read_bytes() == p1.read_bytes()


def test_fence_round_trip(tmp_path: Path) -> None:
    s = make_scenario()
    b = build("px4")
    fence = build_fence(s, [(3, 4), (4, 4), (8, 8)], inclusion=True)
    p1, p2 = tmp_path / "uav1.fence.waypoints", tmp_path / "x.fence.waypoints"
    write_wpl(p1, fence, b.home)
    back = read_wpl(p1)
    assert back.mission_type == 1
    assert back.items == fence
    write_wpl(p2, back.items, back.home)
    assert p2.read_bytes() == p1.read_bytes()


def test_layout_header_home_row_and_columns() -> None:
    b = build("px4")
    lines = format_wpl(b.items, b.home, "px4").splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [ln.split("\t") for ln in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert len(rows) == len(b.items) + 1
    assert rows[0][:4] == ["0", "0", "0", "16"]  # home row
    assert rows[1][:4] == ["1", "1", "3", "22"]  # seq 0 takeoff, current
    lat = rows[1][8]
    assert len(lat.split(".")[1]) == 7
    assert int(round(float(lat) * 1e7)) == b.items[0].x


def test_ardupilot_rows_are_the_items_with_home_first() -> None:
    b = build("ardupilot")
    rows = format_wpl(b.items, b.home, "ardupilot").splitlines()[1:]
    assert len(rows) == len(b.items)
    assert rows[1].split("\t")[3] == "22"


def test_pymavlink_mavwp_reads_our_file(tmp_path: Path) -> None:
    from pymavlink import mavwp

    b = build("ardupilot")
    path = tmp_path / "m.waypoints"
    write_wpl(path, b.items, b.home, "ardupilot")
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    assert n == len(b.items)
    for i, it in enumerate(b.items):
        w = loader.wp(i)
        assert (w.command, w.frame, w.seq) == (it.command, it.frame, it.seq)
        if it.frame != 2:
            assert round(w.x * 1e7) == it.x and round(w.y * 1e7) == it.y


def test_whitespace_separated_and_comments_are_accepted() -> None:
    text = ("QGC WPL 110\n# comment\n0 1 0 16 0 0 0 0 47.1 8.1 0 1\n"
            "1 0 3 16 0 0 0 nan 47.2 8.2 50 1\n")
    data = parse_wpl(text, "ws.waypoints")
    assert data.home == (47.1, 8.1, 0.0)
    assert len(data.items) == 1 and data.items[0].x == 472000000


@pytest.mark.parametrize("text,where", [
    ("QGC WPL 100\n", "line 1"),
    ("", "line 1"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\n", "line 2: expected 12"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t3\t16\tx\t0\t0\t0\t47\t8\t5\t1\n",
     "line 3: field P1"),
    ("QGC WPL 110\n0\t1\t0\t16.5\t0\t0\t0\t0\t47\t8\t0\t1\n", "line 2: field COMMAND"),
    ("QGC WPL 110\n", "no home row"),
])
def test_errors_name_file_line_and_field(text: str, where: str) -> None:
    with pytest.raises(MissionFileError) as exc:
        parse_wpl(text, "bad.waypoints")
    assert str(exc.value).startswith("bad.waypoints: ") and where in str(exc.value)


@settings(max_examples=60, deadline=None)
@given(items=mission_items(),
       home=st.tuples(st.floats(-89, 89), st.floats(-180, 180), st.floats(-500, 9000)))
def test_any_px4_mission_round_trips_bit_exact(items: list[MissionItem],
                                               home: tuple[float, float, float]) -> None:
    text = format_wpl(items, home, "px4")
    back = parse_wpl(text, "w.waypoints", "px4")
    assert back.items == items
    assert format_wpl(back.items, back.home, "px4") == text
