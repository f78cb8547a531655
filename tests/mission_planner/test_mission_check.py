"""`mavplan check` rules: every defect once, at its item number."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from mission_planner.geofence import build_fence
from mission_planner.mission_builder import build_mission
from mission_planner.mission_check import Problem, check
from mission_planner.mission_items import MissionItem, renumber
from tests.mission_planner.test_mission_builder import PATH, make_scenario

NAN = float("nan")


def mission(autopilot: str = "px4") -> list[MissionItem]:
    return build_mission(make_scenario(), 1, PATH, autopilot).items


def at(probs: list[Problem]) -> list[int]:
    return [p.seq for p in probs]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_built_missions_are_clean(autopilot: str) -> None:
    assert check(mission(autopilot), autopilot) == []


def test_each_defect_reported_once_with_its_item_number() -> None:
    items = mission("px4")
    items[1] = replace(items[1], frame=3)                 # DO_CHANGE_SPEED in frame 3
    items[2] = replace(items[2], param1=NAN)              # NaN outside param4
    items[3] = replace(items[3], x=0, y=0)                # lat = lon = 0
    items[4] = replace(items[4], seq=9, current=1)        # bad seq, second current
    items.append(replace(items[-1], seq=len(items), command=18))  # LOITER_TURNS: PX4 refuses
    last = len(items) - 1
    probs = check(items, "px4")
    assert at(probs) == [1, 2, 3, 4, 4, last]
    text = [str(p) for p in probs]
    assert text[0].startswith("item 1: frame 3 not accepted by PX4 for command 178")
    assert "param1 is NaN" in text[1]
    assert "latitude = longitude = 0" in text[2]
    assert any("seq is 9, expected 4" in t for t in text)
    assert any("current=1 again" in t for t in text)
    assert "command 18 is not supported by PX4" in text[5]


def test_ranges_and_infinity() -> None:
    items = mission("px4")
    items[2] = replace(items[2], x=910_000_000)
    items[3] = replace(items[3], y=-1_810_000_000, z=float("inf"))
    probs = check(items, "px4")
    assert at(probs) == [2, 3, 3]
    assert "latitude" in probs[0].message and "longitude" in probs[2].message
    assert "z is infinite" in probs[1].message


def test_no_current_is_reported_once() -> None:
    items = [replace(it, current=0) for it in mission("px4")]
    probs = check(items, "px4")
    assert [str(p) for p in probs] == ["item 0: no item has current=1 (exactly one must)"]


def test_ardupilot_needs_takeoff_at_seq_1() -> None:
    items = mission("ardupilot")
    del items[1]
    items = renumber(items)
    probs = check(items, "ardupilot")
    assert at(probs) == [1]
    assert "NAV_TAKEOFF" in probs[0].message
    assert check(items, "ardupilot", on_ground=False) == []


def test_terrain_frame_is_px4_error_but_ardupilot_ok() -> None:
    items = mission("ardupilot")
    items[3] = replace(items[3], frame=10)
    assert at(check(items, "px4")) == [3]
    assert check(items, "ardupilot") == []


def test_fence_command_in_mission_is_refused() -> None:
    items = mission("px4")
    items[2] = replace(items[2], command=5002)
    assert at(check(items, "px4")) == [2]


def test_capacity() -> None:
    base = mission("px4")
    wp = base[2]
    items = renumber(base[:2] + [wp] * 999)
    probs = check(items, "px4")
    assert len(probs) == 1 and probs[0].seq == 1000 and "capacity of 1000" in probs[0].message
    ardu = renumber(mission("ardupilot")[:3] + [wp] * 648)
    assert at(check(ardu, "ardupilot")) == [650]


def fence() -> list[MissionItem]:
    return build_fence(make_scenario(), [(3, 4), (4, 4), (8, 8)])


def test_fence_is_clean() -> None:
    assert check(fence(), "px4") == []


def test_fence_vertex_count_below_three() -> None:
    f = fence()  # polygon A: items 0-3, polygon B: items 4-7
    f = [replace(it, param1=2.0) if it.seq in (4, 5) else it for it in f]
    f = renumber(f[:6] + f[8:])
    probs = check(f, "px4")
    assert [str(p) for p in probs] == [
        "item 4: polygon vertex count (param1) is 2; must be >= 3"]


def test_fence_vertex_count_inconsistent_and_short() -> None:
    f = fence()
    f[2] = replace(f[2], param1=5.0)
    probs = check(f, "px4")
    assert at(probs) == [2]
    assert "differs from its polygon's 4" in probs[0].message
    short = renumber(fence()[:7])
    probs = check(short, "px4")
    assert [str(p) for p in probs] == ["item 4: polygon declares 4 vertices but only 3 follow"]


def test_fence_capacity_px4() -> None:
    cells = [(x, y) for x in range(0, 12, 2) for y in range(0, 10, 2)]  # 30 squares
    f = build_fence(make_scenario(), cells)
    probs = check(f, "px4")
    assert at(probs) == [64]


def test_ardupilot_refuses_nan_param4_where_it_is_not_a_yaw() -> None:
    items = mission("ardupilot")
    items[2] = replace(items[2], param4=NAN)  # DO_CHANGE_SPEED
    assert at(check(items, "ardupilot")) == [2]
    assert check(mission("px4"), "px4") == []


def test_ardupilot_positional_in_mission_frame_is_reported() -> None:
    items = mission("ardupilot")
    items[4] = replace(items[4], frame=2)
    (prob,) = check(items, "ardupilot")
    assert prob.seq == 4 and "AMSL" in prob.message


def test_nan_vertex_count_is_reported_once() -> None:
    f = fence()
    f[0] = replace(f[0], param1=NAN)
    assert [str(p) for p in check(f, "px4")] == [
        "item 0: param1 is NaN (only param4 may be NaN)"]


# --- each rule's message, field and boundary, on hand-made lists ---------------------------

def it(seq: int, command: int = 16, frame: int = 3, mission_type: int = 0,
       **kw: float) -> MissionItem:
    values: dict[str, Any] = dict(current=1 if seq == 0 else 0, autocontinue=1, param1=0.0,
                                  param2=0.0, param3=0.0, param4=0.0, x=471000000,
                                  y=81000000, z=20.0)
    values.update(kw)
    return MissionItem(seq=seq, frame=frame, command=command,
                       mission_type=mission_type, **values)


def found(probs: list[Problem]) -> list[tuple[int, str, str]]:
    return [(p.seq, p.field, p.message) for p in probs]


def px4(*more: MissionItem) -> list[MissionItem]:
    """A PX4 mission: takeoff (current), the given items renumbered from 1."""
    return [it(0, 22)] + [replace(m, seq=i + 1) for i, m in enumerate(more)]


def ardu(*more: MissionItem) -> list[MissionItem]:
    """An ArduPilot mission: home, takeoff, the given items renumbered from 2."""
    return [it(0, frame=0), it(1, 22, current=0)] + [replace(m, seq=i + 2)
                                                     for i, m in enumerate(more)]


def test_unknown_autopilot_and_empty_list() -> None:
    with pytest.raises(ValueError, match="^autopilot must be px4 or ardupilot, got 'inav'$"):
        check([it(0)], "inav")
    assert check([], "px4") == [] and check([], "ardupilot") == []


@pytest.mark.parametrize("autopilot,mtype,command,cap", [
    ("px4", 0, 16, 1000), ("px4", 1, 5004, 64), ("px4", 2, 5100, 32), ("ardupilot", 0, 16, 650),
])
def test_capacity_boundary_and_message(autopilot: str, mtype: int, command: int,
                                       cap: int) -> None:
    def full(n: int) -> list[MissionItem]:
        first = it(0, 22) if mtype == 0 else it(0, command, mission_type=mtype, param1=5.0)
        take = [first, it(1, 22, current=0)] if autopilot == "ardupilot" else [first]
        return renumber(take + [it(1, command, mission_type=mtype, param1=5.0)]
                        * (n - len(take)))

    assert check(full(cap), autopilot) == []
    tname = {0: "mission", 1: "fence", 2: "rally"}[mtype]
    assert found(check(full(cap + 1), autopilot)) == [
        (cap, "count", f"{cap + 1} {tname} items exceed the {autopilot} capacity of {cap} "
                       f"(items {cap}..{cap} do not fit)")]


def test_ardupilot_fence_capacity_is_not_checked() -> None:
    fence = [it(i, 5003, mission_type=1, param1=5.0, current=int(i == 0)) for i in range(70)]
    assert check(fence, "ardupilot") == []


def test_home_row_does_not_count_towards_px4_capacity() -> None:
    rows = renumber([it(0, frame=0)] + [it(1, current=1)] + [it(1)] * 999)
    assert len(rows) == 1001 and check(rows, "px4", home_row=True) == []
    over = renumber(rows + [it(1)])
    assert found(check(over, "px4", home_row=True)) == [
        (1001, "count", "1001 mission items exceed the px4 capacity of 1000 "
                        "(items 1001..1001 do not fit)")]


def test_home_row_rules_for_a_fence_file() -> None:
    fence = [replace(f, seq=f.seq + 1) for f in
             build_fence(make_scenario(), [(3, 4), (4, 4), (8, 8)])]
    home = it(0, frame=0, current=1)        # a mission item in a fence list, current=1
    assert check([home, *fence], "px4", home_row=True) == []
    assert check([home, *fence], "ardupilot", home_row=True) == []
    no_current = [home] + [replace(f, current=0) for f in fence]
    assert found(check(no_current, "px4", home_row=True)) == [
        (1, "current", "no item has current=1 (exactly one must)")]
    # without home_row the same rows are a fence list with a stray mission item
    assert found(check([home, *fence], "px4", mission_type=1)) == [
        (0, "mission_type", "mission_type 0 in a fence list (1)"),
        (0, "command", "command 16 is not a fence command (5000-5004)"),
        (1, "current", "current=1 again (item 0 is already current; exactly one must be)")]


def test_home_row_of_a_mission_takes_its_type_from_the_next_row() -> None:
    rows = [it(0, frame=0, current=0, mission_type=1), it(1, 22, current=1), it(2)]
    assert found(check(rows, "px4", home_row=True)) == []
    assert check([it(0, frame=0)], "px4", home_row=True) == []


def test_home_row_range_is_checked_but_zero_zero_is_allowed() -> None:
    rows = [it(0, frame=0, current=0, x=0, y=0), it(1, 22, current=1)]
    assert check(rows, "px4", home_row=True) == []
    rows[0] = replace(rows[0], x=900_000_001, command=17)
    assert found(check(rows, "px4", home_row=True)) == [
        (0, "x", "latitude 90.0000001 outside [-90, 90]")]


def test_currents_and_flags() -> None:
    items = px4(it(1, current=1), it(2, current=2), it(3, autocontinue=2), it(4, current=1))
    assert found(check(items, "px4")) == [
        (1, "current", "current=1 again (item 0 is already current; exactly one must be)"),
        (2, "current", "current must be 0 or 1, got 2"),
        (3, "autocontinue", "autocontinue must be 0 or 1, got 2"),
        (4, "current", "current=1 again (item 0 is already current; exactly one must be)")]
    assert check(px4(it(1, autocontinue=0)), "px4") == []


def test_seq_and_type_messages() -> None:
    items = px4(it(1), it(2, mission_type=2))
    items[1] = replace(items[1], seq=5)
    assert found(check(items, "px4")) == [
        (1, "seq", "seq is 5, expected 1"),
        (2, "mission_type", "mission_type 2 in a mission list (0)")]
    assert found(check([it(0, mission_type=0)], "px4", mission_type=7)) == [
        (0, "mission_type", "mission_type 0 in a 7 list (7)")]


def test_ardupilot_takeoff_messages() -> None:
    assert found(check([it(0, frame=0)], "ardupilot")) == [
        (1, "count", "ArduPilot needs NAV_TAKEOFF at seq 1 (seq 0 is home); the mission ends "
                     "before it")]
    assert check([it(0, frame=0)], "ardupilot", on_ground=False) == []
    items = ardu()
    items[1] = replace(items[1], command=16)
    assert found(check(items, "ardupilot")) == [
        (1, "command", "ArduPilot needs NAV_TAKEOFF (22) at seq 1, got command 16")]
    fence = [it(0, 5003, mission_type=1, param1=5.0)]
    assert check(fence, "ardupilot") == []


@pytest.mark.parametrize("name", ["param1", "param2", "param3", "param4", "z"])
def test_infinity_in_any_float(name: str) -> None:
    change: dict[str, Any] = {name: float("-inf")}
    probs = check(px4(replace(it(1), **change)), "px4")
    assert found(probs) == [(1, name, f"{name} is infinite")]


@pytest.mark.parametrize("name", ["param1", "param2", "param3", "z"])
def test_nan_outside_param4(name: str) -> None:
    change: dict[str, Any] = {name: NAN}
    probs = check(px4(replace(it(1, 20, frame=2), **change)), "px4")
    assert found(probs) == [(1, name, f"{name} is NaN (only param4 may be NaN)")]


def test_param4_nan_rules() -> None:
    assert check(px4(it(1, 178, frame=2, param4=NAN)), "px4") == []
    for yaw_cmd in (16, 21, 22, 84, 85):
        assert check(ardu(it(2, yaw_cmd, param4=NAN)), "ardupilot") == [], yaw_cmd
    assert found(check(ardu(it(2, 178, frame=2, param4=NAN)), "ardupilot")) == [
        (2, "param4", "param4 is NaN, which ArduPilot refuses for command 178")]
    # an unknown command is reported as such, not also for its NaN
    assert found(check(ardu(it(2, 9999, param4=NAN)), "ardupilot")) == [
        (2, "command", "command 9999 is not supported by ArduPilot missions")]


def test_commands_in_the_wrong_list() -> None:
    assert found(check(px4(it(1, 5100)), "px4")) == [
        (1, "command", "command 5100 belongs in a rally list, not a mission")]
    assert found(check(px4(it(1, 5003)), "px4")) == [
        (1, "command", "command 5003 belongs in a fence list, not a mission")]
    fence = [it(0, 5003, mission_type=1, param1=5.0), it(1, 16, mission_type=1)]
    assert found(check(fence, "px4")) == [
        (1, "command", "command 16 is not a fence command (5000-5004)")]
    rally = [it(0, 5100, mission_type=2), it(1, 5003, mission_type=2, param1=5.0)]
    assert found(check(rally, "px4")) == [
        (1, "command", "command 5003 is not a rally point (5100)")]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("x,y,bad", [
    (900_000_000, 1_800_000_000, []), (-900_000_000, -1_800_000_000, []),
    (900_000_001, 0, [("x", "latitude 90.0000001 outside [-90, 90]")]),
    (-900_000_001, 5, [("x", "latitude -90.0000001 outside [-90, 90]")]),
    (5, 1_800_000_001, [("y", "longitude 180.0000001 outside [-180, 180]")]),
    (5, -1_800_000_001, [("y", "longitude -180.0000001 outside [-180, 180]")]),
    (0, 0, [("position", "latitude = longitude = 0 (ArduPilot reads it as 'current "
                         "position'; never intended)")]),
    (0, 1, []), (1, 0, []),
])
def test_position_ranges(autopilot: str, x: int, y: int, bad: list[tuple[str, str]]) -> None:
    items = (px4 if autopilot == "px4" else ardu)(it(1, x=x, y=y))
    n = len(items) - 1
    assert found(check(items, autopilot)) == [(n, f, m) for f, m in bad]


@pytest.mark.parametrize("frame", [0, 3, 5, 6, 10, 11])
def test_position_checked_in_every_global_frame(frame: int) -> None:
    (prob,) = [p for p in check(ardu(it(2, frame=frame, x=0, y=0)), "ardupilot")]
    assert (prob.seq, prob.field) == (2, "position")


def test_position_not_checked_for_other_frames_or_commands() -> None:
    assert check(ardu(it(2, 178, frame=3, x=0, y=0)), "ardupilot") == []
    assert check(px4(it(1, 178, frame=2, x=2_000_000_000)), "px4") == []
    (prob,) = check(ardu(it(2, 16, frame=2, x=0, y=0)), "ardupilot")
    assert prob.field == "frame" and "AMSL" in prob.message
    assert check([it(0, frame=0, x=0, y=0), it(1, 22, current=0)], "ardupilot") == []
    assert [p.field for p in check([it(0, 22, x=0, y=0)], "px4")] == ["position"]


def test_frame_and_command_messages() -> None:
    cases = [
        ("px4", it(1, 16, frame=2), "frame",
         "frame 2 not accepted by PX4 for command 16 (use 0, 3, 5 or 6)"),
        ("px4", it(1, 178, frame=3), "frame",
         "frame 3 not accepted by PX4 for command 178 (use 2, MAV_FRAME_MISSION)"),
        ("px4", it(1, 18), "command", "command 18 is not supported by PX4 missions"),
        ("ardupilot", it(1, 16, frame=2), "frame",
         "frame 2 on positional command 16: ArduPilot would read its altitude as AMSL (use 3 "
         "for relative, 0 for AMSL)"),
        ("ardupilot", it(1, 16, frame=4), "frame",
         "frame 4 not accepted by ArduPilot for command 16 (use 0, 3, 5 or 6)"),
        ("ardupilot", it(1, 18, frame=1), "frame",
         "frame 1 not accepted by ArduPilot for command 18 (use 0, 3, 5 or 6)"),
        ("ardupilot", it(1, 9999), "command",
         "command 9999 is not supported by ArduPilot missions"),
    ]
    for autopilot, item, field, message in cases:
        items = (px4 if autopilot == "px4" else ardu)(item)
        assert found(check(items, autopilot)) == [(len(items) - 1, field, message)], message


def test_accepted_frames() -> None:
    for frame in (0, 3, 5, 6):
        assert check(px4(it(1, 16, frame=frame)), "px4") == [], frame
    for frame in (0, 3, 5, 6, 10, 11):
        assert check(ardu(it(2, 16, frame=frame)), "ardupilot") == [], frame
    for frame in (0, 2, 3, 7):  # ArduPilot ignores the frame of non-positional commands
        assert check(ardu(it(2, 178, frame=frame, x=1, y=1)), "ardupilot") == [], frame
    assert check(px4(it(1, 20, frame=2)), "px4") == []


def test_circle_radius() -> None:
    def circle(r: float) -> list[MissionItem]:
        return [it(0, 5004, frame=0, mission_type=1, param1=r)]

    assert check(circle(0.001), "px4") == []
    assert found(check(circle(0.0), "px4")) == [
        (0, "param1", "circle radius (param1) must be > 0, got 0")]
    assert found(check(circle(-2.5), "px4")) == [
        (0, "param1", "circle radius (param1) must be > 0, got -2.5")]
    assert [p.field for p in check(circle(NAN), "px4")] == ["param1", "param1"]
    rally = [it(0, 5100, mission_type=2, param1=0.0)]
    assert check(rally, "px4") == []


def polygon(*counts: float, command: int = 5001, start: int = 0) -> list[MissionItem]:
    return [it(start + i, command, frame=0, mission_type=1, param1=c, x=471000000 + i)
            for i, c in enumerate(counts)]


@pytest.mark.parametrize("counts,expected", [
    ((3.0, 3.0, 3.0), []),
    ((3.4, 3.4, 3.4), []),                           # rounded to 3
    ((2.6, 2.6, 2.6), []),                           # rounded to 3
    ((3.6, 3.6, 3.6), [(0, "polygon declares 4 vertices but only 3 follow")]),
    ((2.4, 2.4, 2.4), [(0, "polygon vertex count (param1) is 2.4; must be >= 3")]),
    ((0.0,), [(0, "polygon vertex count (param1) is 0; must be >= 3")]),
    ((3.0, 3.0, 3.0, 3.0, 3.0, 3.0), []),             # two polygons of three
    ((3.0, 3.0, 3.0, 3.0), [(3, "polygon declares 3 vertices but only 1 follow")]),
    ((3.0, 4.0, 3.0), [(1, "vertex count (param1) 4 differs from its polygon's 3 (item 0)")]),
    ((2.0, 2.0, 3.0, 3.0, 3.0), [(0, "polygon vertex count (param1) is 2; must be >= 3")]),
    ((2.0, 1.0, 3.0, 3.0), [(0, "polygon vertex count (param1) is 2; must be >= 3"),
                            (1, "polygon vertex count (param1) is 1; must be >= 3"),
                            (2, "polygon declares 3 vertices but only 2 follow")]),
])
def test_polygon_vertex_counts(counts: tuple[float, ...],
                               expected: list[tuple[int, str]]) -> None:
    assert found(check(polygon(*counts), "px4")) == [(s, "param1", m) for s, m in expected]


def test_polygon_with_unreadable_counts() -> None:
    # the count comes from the next finite vertex; NaN is reported once, where it is
    assert found(check(polygon(NAN, NAN, 3.0), "px4")) == [
        (0, "param1", "param1 is NaN (only param4 may be NaN)"),
        (1, "param1", "param1 is NaN (only param4 may be NaN)")]
    assert [p.seq for p in check(polygon(NAN, 5.0, 5.0), "px4")] == [0, 0]
    assert found(check(polygon(NAN, NAN), "px4")) == [
        (0, "param1", "param1 is NaN (only param4 may be NaN)"),
        (1, "param1", "param1 is NaN (only param4 may be NaN)")]
    # an all-NaN polygon is skipped as a whole; the next polygon is still checked
    mixed = renumber(polygon(NAN) + polygon(3.0, 3.0, command=5002))
    assert [p.message for p in check(mixed, "px4")][-1] == (
        "polygon declares 3 vertices but only 2 follow")
    assert check(polygon(3.0, NAN, 3.0), "px4")[0].message.startswith("param1 is NaN")


def test_polygon_kinds_are_separate_and_a_return_point_breaks_them() -> None:
    two = renumber(polygon(3.0, 3.0) + polygon(3.0, command=5002))
    assert [(p.seq, p.message) for p in check(two, "px4")] == [
        (0, "polygon declares 3 vertices but only 2 follow"),
        (2, "polygon declares 3 vertices but only 1 follow")]
    ret = renumber([it(0, 5000, frame=0, mission_type=1)] + polygon(3.0, 3.0, 3.0))
    assert check(ret, "px4") == []


def test_polygon_after_a_home_row() -> None:
    rows = [it(0, frame=0)] + polygon(3.0, 3.0, start=1)
    rows[1] = replace(rows[1], current=1)
    assert found(check(rows, "px4", home_row=True)) == [
        (1, "param1", "polygon declares 3 vertices but only 2 follow")]
    fine = [it(0, frame=0, param1=2.0, command=5001)] + polygon(3.0, 3.0, 3.0, start=1)
    fine[1] = replace(fine[1], current=1)
    assert check(fine, "px4", home_row=True) == []


def test_positional_commands_are_the_autopilots_own() -> None:
    # DO_SET_ROI_LOCATION (195) has a position for PX4; ArduPilot stores it without one
    zero = "latitude = longitude = 0 (ArduPilot reads it as 'current position'; never intended)"
    assert found(check(px4(it(1, 195, x=0, y=0)), "px4")) == [(1, "position", zero)]
    assert check(ardu(it(2, 195, x=0, y=0)), "ardupilot") == []
    # NAV_LOITER_TURNS (18) has one for ArduPilot; PX4 does not support it
    assert found(check(ardu(it(2, 18, x=0, y=0)), "ardupilot")) == [(2, "position", zero)]


def test_home_row_position_is_checked_for_its_px4_positional_command() -> None:
    fence = [it(1, 5003, frame=0, mission_type=1, param1=5.0, current=1)]
    far = dict(x=910_000_000, y=0)
    roi = [it(0, 195, frame=0, current=0, **far), *fence]
    assert found(check(roi, "ardupilot", home_row=True)) == [
        (0, "x", "latitude 91.0000000 outside [-90, 90]")]
    speed = [it(0, 178, frame=0, current=0, **far), *fence]
    assert check(speed, "ardupilot", home_row=True) == []


def test_default_autopilot_is_px4() -> None:
    items = px4(it(1, 195, x=0, y=0))
    assert check(items) == check(items, "px4") != []


def test_two_row_wpl_takes_its_type_from_the_second_row() -> None:
    rows = [it(0, frame=0, current=0, mission_type=1), it(1, 22, current=1)]
    assert check(rows, "px4", home_row=True) == []


def test_ardupilot_home_row_is_an_item_and_counts() -> None:
    def rows(n: int) -> list[MissionItem]:
        return renumber([it(0, frame=0), it(1, 22, current=0)] + [it(2)] * (n - 2))

    assert check(rows(650), "ardupilot", home_row=True) == []
    assert found(check(rows(651), "ardupilot", home_row=True)) == [
        (650, "count", "651 mission items exceed the ardupilot capacity of 650 "
                       "(items 650..650 do not fit)")]


def test_polygon_after_another_fence_item_is_checked() -> None:
    items = renumber([it(0, 5003, frame=0, mission_type=1, param1=5.0)]
                     + polygon(3.0, 3.0))
    assert [(p.seq, p.message) for p in check(items, "px4")] == [
        (1, "polygon declares 3 vertices but only 2 follow")]


def test_nan_vertex_ends_a_polygon_that_is_too_small() -> None:
    nan_msg = "param1 is NaN (only param4 may be NaN)"
    assert found(check(polygon(2.0, NAN, 3.0, 3.0, 3.0), "px4")) == [
        (0, "param1", "polygon vertex count (param1) is 2; must be >= 3"),
        (1, "param1", nan_msg),
        (4, "param1", "polygon declares 3 vertices but only 1 follow")]


def test_count_of_a_nan_vertex_is_the_first_finite_one() -> None:
    nan_msg = "param1 is NaN (only param4 may be NaN)"
    items = polygon(NAN, NAN, 3.0, 5.0, 5.0, 5.0, 5.0, 5.0)
    assert found(check(items, "px4")) == [(0, "param1", nan_msg), (1, "param1", nan_msg)]
