"""QGC WPL 110: layout, bit-exact round trips, and pymavlink's mavwp as a second reader."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission_planner.errors import MissionFileError
from mission_planner.geofence import build_fence
from mission_planner.mission_builder import MissionBuild, build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.wpl_file import WplData, format_wpl, parse_wpl, read_wpl, scan_wpl, write_wpl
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


# --- exact rows, exact messages (the expected texts are written out by hand) ---------------

HOME_ROW = "0\t1\t0\t16\t0\t0\t0\t0\t47.1\t8.1\t0\t1"


def item(seq: int, command: int = 16, frame: int = 3, **kw: float) -> MissionItem:
    values: dict[str, float] = dict(current=0, autocontinue=1, param1=0.0, param2=0.0,
                                    param3=0.0, param4=0.0, x=471000000, y=81000000, z=20.0)
    values.update(kw)
    return MissionItem(seq=seq, frame=frame, command=command, **values)  # type: ignore[arg-type]


def test_rows_written_column_by_column() -> None:
    items = [item(0, 22, current=1, param4=float("nan"), x=473985642, y=-85461928, z=60.0),
             item(1, 178, frame=2, param1=1.0, param2=12.5, param3=-1.0, x=7, y=-3, z=0.0)]
    text = format_wpl(items, (47.25, -8.5, 412.5), "px4")
    assert text == ("QGC WPL 110\n"
                    "0\t0\t0\t16\t0.0\t0.0\t0.0\t0.0\t47.2500000\t-8.5000000\t412.5\t1\n"
                    "1\t1\t3\t22\t0.0\t0.0\t0.0\tnan\t47.3985642\t-8.5461928\t60.0\t1\n"
                    "2\t0\t2\t178\t1.0\t12.5\t-1.0\t0.0\t7\t-3\t0.0\t1\n")


def test_ardupilot_writes_a_home_row_for_an_empty_list_or_a_fence() -> None:
    home = (47.0, 8.0, 5.0)
    empty = format_wpl([], home, "ardupilot").splitlines()
    assert empty == ["QGC WPL 110", "0\t0\t0\t16\t0.0\t0.0\t0.0\t0.0\t47.0000000\t8.0000000"
                     "\t5.0\t1"]
    fence = [replace(item(0, 5003, frame=0, param1=30.0), mission_type=1)]
    rows = format_wpl(fence, home, "ardupilot").splitlines()[1:]
    assert [r.split("\t")[:4] for r in rows] == [["0", "0", "0", "16"], ["1", "0", "0", "5003"]]


@pytest.mark.parametrize("field", ["param1", "param2", "param3", "param4", "z"])
def test_an_infinite_value_is_refused_naming_file_and_row(field: str) -> None:
    change: dict[str, Any] = {field: float("-inf")}
    items = [item(0, current=1), replace(item(1), **change)]
    with pytest.raises(MissionFileError) as exc:
        format_wpl(items, (47.0, 8.0, 0.0), "px4", "out.waypoints")
    assert str(exc.value) == ("out.waypoints: row 2: cannot write an infinite value (-inf) "
                              "into a WPL file")


def test_write_wpl_refuses_infinity_without_touching_the_file(tmp_path: Path) -> None:
    path = tmp_path / "m.waypoints"
    path.write_text("old\n")
    with pytest.raises(MissionFileError, match=r"m\.waypoints: row 1: cannot write"):
        write_wpl(path, [item(0, z=float("inf"))], (47.0, 8.0, 0.0))
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["m.waypoints"]


def test_scan_keeps_line_numbers_indexes_and_every_defect() -> None:
    text = ("\n\nQGC WPL 110\n" + HOME_ROW + "\n# note\n\n"
            "7\t0\t3\t16\tx\t0\t0\t0\t47.2\t8.2\t1e40\t1\n"
            "2\t0\t3\t16\t0\t0\t0\t0\t47.3\t8.3\n")
    scan = scan_wpl(text, "s.waypoints")
    assert scan.src == "s.waypoints" and scan.header_line == 3
    assert [(r.index, r.line) for r in scan.rows] == [(0, 4), (1, 7), (2, 8)]
    assert scan.rows[0].defects == () and scan.rows[0].bad == frozenset()
    assert scan.rows[0].item == item(0, frame=0, current=1, z=0.0)
    r1 = scan.rows[1]
    assert r1.bad == {"param1"} and r1.defects == ("field P1: not a number: 'x'",)
    assert r1.item == item(7, param1=0.0, x=472000000, y=82000000, z=float("inf"))
    r2 = scan.rows[2]
    assert r2.bad == {"*"}
    assert r2.defects == ("expected 12 tab-separated fields (INDEX CURRENT FRAME COMMAND P1 "
                          "P2 P3 P4 LAT LON ALT AUTOCONTINUE), got 10",)
    assert r2.item == MissionItem(seq=2, frame=0, command=0, current=0, autocontinue=1,
                                  param1=0.0, param2=0.0, param3=0.0, param4=0.0, x=0, y=0,
                                  z=0.0)


def test_an_empty_tab_field_is_that_field_not_a_short_row() -> None:
    row = "1\t0\t3\t16\t\t0\t0\t0\t47.2\t8.2\t5\t1"
    (_, r) = scan_wpl(f"QGC WPL 110\n{HOME_ROW}\n{row}\n").rows
    assert r.defects == ("field P1: not a number: ''",)


@pytest.mark.parametrize("cols,bad,defect,value", [
    # seq falls back to the row's index, autocontinue to 1, other integers to 0
    ({0: "x"}, "seq", "field INDEX: not a number: 'x'", ("seq", 1)),
    ({0: "1.5"}, "seq", "field INDEX: not an integer: '1.5'", ("seq", 1)),
    ({0: "inf"}, "seq", "field INDEX: not an integer: 'inf'", ("seq", 1)),
    ({1: "2147483648"}, "current", "field CURRENT: out of range: '2147483648'",
     ("current", 0)),
    ({1: "-2147483649"}, "current", "field CURRENT: out of range: '-2147483649'",
     ("current", 0)),
    ({11: "y"}, "autocontinue", "field AUTOCONTINUE: not a number: 'y'",
     ("autocontinue", 1)),
    ({3: "16.5"}, "command", "field COMMAND: not an integer: '16.5'", ("command", 0)),
    ({8: "nan"}, "x", "field LAT: not finite: 'nan'", ("x", 0)),
    ({9: "-inf"}, "y", "field LON: not finite: '-inf'", ("y", 0)),
    ({8: "214.7483648"}, "x",
     "field LAT: out of range: '214.7483648' (must be in [-90, 90])", ("x", 0)),
    ({9: "-214.7483649"}, "y",
     "field LON: out of range: '-214.7483649' (must be in [-180, 180])", ("y", 0)),
    ({2: "2", 8: "1.5", 9: "3"}, "x", "field LAT: not an integer: '1.5'", ("x", 0)),
    ({10: "z"}, "z", "field ALT: not a number: 'z'", ("z", 0.0)),
])
def test_each_bad_field_is_named_and_neutral(cols: dict[int, str], bad: str, defect: str,
                                             value: tuple[str, float]) -> None:
    fields = ["1", "0", "3", "16", "0", "0", "0", "0", "47.2", "8.2", "5", "0"]
    for i, v in cols.items():
        fields[i] = v
    (_, r) = scan_wpl(f"QGC WPL 110\n{HOME_ROW}\n" + "\t".join(fields) + "\n").rows
    assert r.bad == {bad} and r.defects == (defect,)
    assert getattr(r.item, value[0]) == value[1]


def test_integer_and_coordinate_limits_are_accepted() -> None:
    rows = ["1\t2147483647\t3\t16\t0\t0\t0\t0\t214.7483647\t-214.7483648\t5\t1",
            "2\t-2147483648\t2\t16\t0\t0\t0\t0\t2147483647\t-2147483648\t5\t1"]
    scan = scan_wpl("QGC WPL 110\n" + HOME_ROW + "\n" + "\n".join(rows) + "\n")
    assert [r.defects for r in scan.rows] == [(), (), ()]
    a, b = scan.rows[1].item, scan.rows[2].item
    assert (a.current, a.x, a.y) == (2147483647, 2147483647, -2147483648)
    assert (b.current, b.x, b.y) == (-2147483648, 2147483647, -2147483648)


def test_an_unreadable_frame_reads_coordinates_as_degrees() -> None:
    row = "1\t0\tq\t16\t0\t0\t0\t0\t47.25\t8.5\t5\t1"
    (_, r) = scan_wpl(f"QGC WPL 110\n{HOME_ROW}\n{row}\n").rows
    assert r.bad == {"frame"} and (r.item.x, r.item.y) == (472500000, 85000000)


def test_list_type_from_commands() -> None:
    def scan(*commands: str) -> int:
        rows = [f"{i + 1}\t0\t0\t{c}\t0\t0\t0\t0\t47.2\t8.2\t5\t1" for i, c in
                enumerate(commands)]
        return scan_wpl("QGC WPL 110\n" + "\n".join([HOME_ROW, *rows]) + "\n").mission_type

    assert scan("5001", "5001", "5004") == 1
    assert scan("5100", "5100") == 2
    assert scan("5100", "5001") == 0
    assert scan("16") == 0
    assert scan() == 0
    assert scan("5100", "x") == 2  # an unreadable command does not decide


@pytest.mark.parametrize("text,message", [
    ("\n\nQGC WPL 100\n", "b.waypoints: line 3: expected header 'QGC WPL 110', got "
                          "'QGC WPL 100'"),
    ("", "b.waypoints: line 1: expected header 'QGC WPL 110', got 'an empty file'"),
    ("  \n", "b.waypoints: line 1: expected header 'QGC WPL 110', got 'an empty file'"),
    ("x" * 80, "b.waypoints: line 1: expected header 'QGC WPL 110', got '" + "x" * 60 + "'"),
    ("\nQGC WPL 110\n# only a comment\n", "b.waypoints: line 3: no home row (row 0) after "
                                          "the header"),
    (f"QGC WPL 110\n{HOME_ROW}\n1\t0\t3\t16\t0\t0\t0\t0\t47.2\t8.2\t5\t1\t9\n",
     "b.waypoints: line 3: expected 12 tab-separated fields"),
    (f"QGC WPL 110\n{HOME_ROW}\n1\t0\tx\t16\ty\t0\t0\t0\t47.2\t8.2\t5\t1\n",
     "b.waypoints: line 3: field FRAME: not a number: 'x'"),
])
def test_parse_messages_in_full(text: str, message: str) -> None:
    with pytest.raises(MissionFileError) as exc:
        parse_wpl(text, "b.waypoints")
    assert str(exc.value).startswith(message)


def test_parse_px4_drops_home_and_renumbers_ardupilot_keeps_it() -> None:
    text = ("QGC WPL 110\n" + HOME_ROW + "\n"
            "1\t1\t3\t22\t0\t0\t0\t0\t47.2\t8.2\t30\t1\n"
            "2\t0\t3\t16\t0\t0\t0\t0\t47.3\t8.3\t30\t1\n")
    px4 = parse_wpl(text, autopilot="px4")
    ardu = parse_wpl(text, autopilot="ardupilot")
    take = item(0, 22, current=1, x=472000000, y=82000000, z=30.0)
    wp = item(1, 16, x=473000000, y=83000000, z=30.0)
    assert px4 == WplData([take, wp], (47.1, 8.1, 0.0))
    home = item(0, frame=0, current=1, z=0.0)
    assert ardu == WplData([home, replace(take, seq=1), replace(wp, seq=2)], (47.1, 8.1, 0.0))


def test_rally_list_round_trips_with_its_type() -> None:
    rally = [replace(item(i, 5100, frame=3, x=471000000 + i, y=81000000 - i, z=40.0),
                     mission_type=2) for i in range(3)]
    data = parse_wpl(format_wpl(rally, (47.0, 8.0, 1.5), "ardupilot"), autopilot="ardupilot")
    assert data == WplData(rally, (47.0, 8.0, 1.5), 2)


def test_read_wpl_names_a_missing_or_undecodable_file(tmp_path: Path) -> None:
    missing = tmp_path / "none.waypoints"
    with pytest.raises(MissionFileError, match=rf"^{missing}: cannot read: "):
        read_wpl(missing)
    bad = tmp_path / "bad.waypoints"
    bad.write_bytes(b"QGC WPL 110\n\xff\xfe\n")
    with pytest.raises(MissionFileError, match=rf"^{bad}: cannot read: .*utf-8"):
        read_wpl(bad)


def test_read_wpl_passes_file_name_and_autopilot(tmp_path: Path) -> None:
    path = tmp_path / "m.waypoints"
    path.write_text("QGC WPL 110\n" + HOME_ROW + "\n1\t1\t3\t22\t0\t0\t0\t0\t47.2\t8.2\t30\t1\n")
    assert [it.seq for it in read_wpl(path, "ardupilot").items] == [0, 1]
    assert [it.seq for it in read_wpl(path).items] == [0]
    path.write_text("QGC WPL 110\n")
    with pytest.raises(MissionFileError, match=rf"^{path}: line 2: no home row"):
        read_wpl(path)


def test_an_indented_comment_is_skipped() -> None:
    scan = scan_wpl(f"QGC WPL 110\n{HOME_ROW}\n   # not a row\n")
    assert [r.line for r in scan.rows] == [2]


def test_messages_without_a_file_name_say_wpl() -> None:
    with pytest.raises(MissionFileError, match=r"^<wpl>: line 1: expected header"):
        scan_wpl("")
    with pytest.raises(MissionFileError, match=r"^<wpl>: line 2: no home row"):
        parse_wpl("QGC WPL 110\n")
    with pytest.raises(MissionFileError, match=r"^<wpl>: row 0: cannot write"):
        format_wpl([], (47.0, 8.0, float("inf")))
