"""Mission layouts for PX4 and ArduPilot, and the MissionBuild contract the replanner uses."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from mission_planner.geodesy import georef_for
from mission_planner.mission_builder import build_mission, mission_path
from mission_planner.mission_check import check
from mission_planner.mission_items import deg_to_e7, f32
from mission_planner.scenario import Cell, Scenario, parse_scenario


def scenario_dict(**fleet: Any) -> dict[str, Any]:
    f: dict[str, Any] = {"altitude_m": 60.0, "speed_mps": 12.5,
                         "uav": [{"id": 1, "start": [0, 2], "goal": [9, 6]},
                                 {"id": 2, "start": [0, 8], "goal": [9, 6], "speed_mps": 7.3}]}
    f.update(fleet)
    return {"name": "t", "grid": {"nx": 12, "ny": 10, "cell_size_m": 40.0,
                                  "origin_lat": 47.397742, "origin_lon": 8.545594,
                                  "heading_deg": 15.0},
            "threat": {"n_hostile": 2}, "fleet": f}


def make_scenario(**fleet: Any) -> Scenario:
    return parse_scenario(scenario_dict(**fleet), "test.toml")


PATH: list[Cell] = ([(x, 2) for x in range(0, 5)] + [(5 + i, 3 + i) for i in range(4)]
                    + [(9, 7), (9, 6)])


def test_px4_layout() -> None:
    b = build_mission(make_scenario(), 1, PATH, "px4")
    cmds = [it.command for it in b.items]
    assert cmds[:2] == [22, 178]
    assert cmds[2:-1] == [16] * len(b.waypoint_cells)
    assert cmds[-1] == 21
    assert b.first_waypoint_seq == 2
    assert [it.seq for it in b.items] == list(range(len(b.items)))
    assert [it.frame for it in b.items] == [3, 2] + [3] * (len(b.items) - 2)


def test_ardupilot_layout_has_home_then_takeoff() -> None:
    b = build_mission(make_scenario(), 1, PATH, "ardupilot")
    assert [it.command for it in b.items[:3]] == [16, 22, 178]
    assert b.first_waypoint_seq == 3
    home = b.items[0]
    assert (home.x, home.y) == (deg_to_e7(b.home[0]), deg_to_e7(b.home[1]))
    assert home.frame == 0


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_items_pass_the_checker(autopilot: str) -> None:
    b = build_mission(make_scenario(), 1, PATH, autopilot)
    assert check(b.items, autopilot) == []


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("takeoff", [True, False])
def test_exactly_one_current_and_it_is_the_first(autopilot: str, takeoff: bool) -> None:
    b = build_mission(make_scenario(), 1, PATH, autopilot, include_takeoff=takeoff)
    assert [it.current for it in b.items] == [1] + [0] * (len(b.items) - 1)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_no_zero_position_and_nan_only_in_param4(autopilot: str) -> None:
    b = build_mission(make_scenario(ending="loiter"), 1, PATH, autopilot)
    for it in b.items:
        if it.frame != 2:
            assert (it.x, it.y) != (0, 0)
        for v in (it.param1, it.param2, it.param3, it.z):
            assert not math.isnan(v)


def test_waypoint_cells_map_to_waypoint_seqs() -> None:
    s = make_scenario()
    b = build_mission(s, 1, PATH, "px4")
    assert b.waypoint_cells == [(4, 2), (9, 7), (9, 6)]
    georef = georef_for(s.grid)
    for k, cell in enumerate(b.waypoint_cells):
        it = b.items[b.first_waypoint_seq + k]
        lat, lon = georef.cell_center(cell)
        assert it.command == 16
        assert (it.x, it.y) == (deg_to_e7(lat), deg_to_e7(lon))
        assert it.z == 60.0
        assert it.param2 == 10.0  # acceptance radius: a quarter of the 40 m cell


def test_takeoff_at_start_and_land_at_goal() -> None:
    s = make_scenario()
    b = build_mission(s, 1, PATH, "px4")
    georef = georef_for(s.grid)
    start = georef.cell_center(PATH[0])
    goal = georef.cell_center(PATH[-1])
    assert (b.items[0].x, b.items[0].y) == (deg_to_e7(start[0]), deg_to_e7(start[1]))
    assert b.items[0].z == 60.0
    assert (b.items[-1].x, b.items[-1].y) == (deg_to_e7(goal[0]), deg_to_e7(goal[1]))
    assert b.home == (start[0], start[1], 0.0)


def test_speed_is_the_uavs_speed_as_ground_speed() -> None:
    s = make_scenario()
    b1 = build_mission(s, 1, PATH)
    b2 = build_mission(s, 2, [(0, 8), (1, 8), (2, 8)])
    assert (b1.items[1].param1, b1.items[1].param2) == (1.0, 12.5)
    assert b2.items[1].param2 == f32(7.3)


@pytest.mark.parametrize("ending,cmd,frame", [("land", 21, 3), ("loiter", 17, 3),
                                              ("rtl", 20, 2)])
def test_ending_from_scenario(ending: str, cmd: int, frame: int) -> None:
    b = build_mission(make_scenario(ending=ending), 1, PATH)
    assert (b.items[-1].command, b.items[-1].frame) == (cmd, frame)


def test_replacement_mission_without_takeoff_starts_at_current_cell() -> None:
    s = make_scenario()
    path = PATH[3:]
    for ap, first in (("px4", 1), ("ardupilot", 2)):
        b = build_mission(s, 1, path, ap, include_takeoff=False)
        assert 22 not in [it.command for it in b.items]
        assert b.first_waypoint_seq == first
        assert b.waypoint_cells[0] == path[0]
        assert check(b.items, ap, on_ground=False) == []


def test_max_leg_adds_waypoints() -> None:
    b = build_mission(make_scenario(max_leg_m=80.0), 1, PATH)
    assert b.waypoint_cells == [(2, 2), (4, 2), (5, 3), (6, 4), (7, 5), (8, 6), (9, 7), (9, 6)]


def test_floats_are_float32_exact() -> None:
    b = build_mission(make_scenario(altitude_m=33.3), 2, [(0, 8), (1, 8)])
    for it in b.items:
        for v in (it.param1, it.param2, it.param3, it.param4, it.z):
            assert math.isnan(v) or f32(v) == v


def test_bad_input_is_refused() -> None:
    s = make_scenario()
    with pytest.raises(ValueError):
        build_mission(s, 1, [], "px4")
    with pytest.raises(ValueError):
        build_mission(s, 1, PATH, "inav")


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_every_item_field(autopilot: str) -> None:
    """Params, flags and coordinates of each item, as MAV_CMD defines them (mavlink.io):
    no hold time, acceptance radius s / 4, no pass radius, yaw NaN (unchanged)."""
    sc = make_scenario()
    b = build_mission(sc, 1, PATH, autopilot)
    items = b.items[1:] if autopilot == "ardupilot" else b.items
    takeoff, speed, *wps, land = items
    nan = "nan"

    def fields(it: Any) -> tuple:
        return tuple(nan if isinstance(v, float) and math.isnan(v) else v
                     for v in (it.param1, it.param2, it.param3, it.param4, it.autocontinue,
                               it.mission_type))

    assert fields(takeoff) == (0.0, 0.0, 0.0, nan, 1, 0)
    assert fields(speed) == (1.0, 12.5, -1.0, 0.0, 1, 0) and (speed.x, speed.y, speed.z) == (
        0, 0, 0.0)
    assert all(fields(w) == (0.0, 10.0, 0.0, nan, 1, 0) for w in wps)
    assert fields(land) == (0.0, 0.0, 0.0, nan, 1, 0) and land.z == 0.0
    assert [it.current for it in b.items] == [1] + [0] * (len(b.items) - 1)
    assert [it.seq for it in b.items] == list(range(len(b.items)))


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_rtl_ending_item_has_no_params_and_no_position(autopilot: str) -> None:
    """NAV_RETURN_TO_LAUNCH takes no parameters (mavlink.io): all zero, frame MISSION."""
    rtl = build_mission(make_scenario(ending="rtl"), 1, PATH, autopilot).items[-1]
    assert (rtl.command, rtl.frame, rtl.autocontinue) == (20, 2, 1)
    assert (rtl.param1, rtl.param2, rtl.param3, rtl.param4) == (0.0, 0.0, 0.0, 0.0)
    assert (rtl.x, rtl.y, rtl.z) == (0, 0, 0.0)


def test_refusals_name_what_is_wrong() -> None:
    s = make_scenario()
    with pytest.raises(ValueError, match=r"^autopilot must be one of px4, ardupilot, "
                                         r"got 'inav'$"):
        build_mission(s, 1, PATH, "inav")
    with pytest.raises(ValueError, match=r"^UAV 2: empty path$"):
        build_mission(s, 2, [], "px4")


def test_unknown_ending_is_refused_by_the_builder_too() -> None:
    s = make_scenario()
    odd = dataclasses.replace(s, fleet=dataclasses.replace(s.fleet, ending="hover"))
    with pytest.raises(ValueError, match=r"^unknown ending 'hover'$"):
        build_mission(odd, 1, PATH)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("takeoff", [True, False])
def test_mission_path_reads_back_the_cells_the_mission_flies(autopilot: str,
                                                             takeoff: bool) -> None:
    s = make_scenario(max_leg_m=80.0)
    path = PATH if takeoff else PATH[3:]
    b = build_mission(s, 1, path, autopilot, include_takeoff=takeoff)
    assert mission_path(s, b.items, autopilot) == path


def test_mission_path_of_a_foreign_mission_is_none() -> None:
    s = make_scenario()
    items = build_mission(s, 1, PATH, "px4").items   # take-off (0, 2), waypoint (4, 2), ...
    off_grid = [dataclasses.replace(it, x=0, y=0) if it.command == 16 else it for it in items]
    assert mission_path(s, off_grid, "px4") is None
    lat, lon = georef_for(s.grid).cell_center((2, 5))   # (0, 2) -> (2, 5): no grid direction
    bent = [dataclasses.replace(it, x=deg_to_e7(lat), y=deg_to_e7(lon)) if it.seq == 2 else it
            for it in items]
    assert mission_path(s, bent, "px4") is None
