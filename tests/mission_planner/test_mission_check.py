"""`mavplan check` rules: every defect once, at its item number."""

from __future__ import annotations

from dataclasses import replace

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
