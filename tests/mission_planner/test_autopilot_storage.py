"""What ArduCopter and PX4 keep of each mission item (their download form)."""

from __future__ import annotations

import math

import pytest

from mission_planner.autopilot_storage import (
    ArdupilotRejection,
    ardupilot_check,
    autopilot_name,
    stored_item,
    stored_plan,
)
from mission_planner.mission_builder import build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import load_scenario

NAN = float("nan")


def item(command: int, p: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
         frame: int = 3, z: float = 40.0, seq: int = 1, current: int = 0,
         autocontinue: int = 1) -> MissionItem:
    return MissionItem(seq, frame, command, current, autocontinue, *p, 473977420, 85455940, z)


def test_copter_waypoint_keeps_only_hold_time() -> None:
    got = stored_item(item(16, (3.7, 5.0, 2.0, NAN)), "ardupilot")
    assert (got.param1, got.param2, got.param3, got.param4) == (3.0, 0.0, 0.0, 0.0)
    assert (got.frame, got.x, got.y, got.z) == (3, 473977420, 85455940, 40.0)


def test_copter_takeoff_nan_yaw_becomes_zero_land_yaw_becomes_one() -> None:
    assert stored_item(item(22, (0, 0, 0, NAN)), "ardupilot").param4 == 0.0
    land = stored_item(item(21, (0, 0, 0, NAN), z=0.0), "ardupilot")
    assert land.param4 == 1.0
    assert stored_item(item(21, (0, 0, 0, -90.0), z=0.0), "ardupilot").param4 == -1.0


def test_copter_altitude_kept_in_whole_centimetres_and_frames_folded() -> None:
    got = stored_item(item(16, z=12.3456, frame=6), "ardupilot")
    assert got.z == pytest.approx(12.34, abs=1e-6) and got.frame == 3
    assert stored_item(item(16, frame=5), "ardupilot").frame == 0


def test_copter_change_speed_drops_param4_and_position() -> None:
    got = stored_item(item(178, (1.0, 12.0, -1.0, 7.0), frame=2), "ardupilot")
    assert (got.param1, got.param2, got.param3, got.param4) == (1.0, 12.0, -1.0, 0.0)
    assert (got.frame, got.x, got.y, got.z) == (0, 0, 0, 0.0)


def test_copter_storage_is_idempotent_on_a_built_mission() -> None:
    sc = load_scenario("small")
    items = build_mission(sc, 1, [(0, 2), (1, 3), (2, 3), (3, 4)], "ardupilot").items
    once = [stored_item(it, "ardupilot") for it in items]
    assert [stored_item(it, "ardupilot") for it in once] == once
    assert once != [it for it in items]  # what was sent is not what is kept


def test_copter_refuses_what_ardupilot_refuses() -> None:
    assert ardupilot_check(item(16, (NAN, 0, 0, 0))) == 6          # INVALID_PARAM1
    assert ardupilot_check(item(178, (1, 2, 3, NAN), frame=2)) == 9  # NaN: param4 of nav only
    assert ardupilot_check(item(16, (0, 0, 0, math.inf))) == 9     # INVALID_PARAM4
    assert ardupilot_check(item(16, frame=1)) == 2                 # UNSUPPORTED_FRAME
    assert ardupilot_check(item(4242)) == 3                         # UNSUPPORTED
    with pytest.raises(ArdupilotRejection) as exc:
        stored_item(item(4242), "ardupilot")
    assert exc.value.result == 3


def test_home_item_becomes_the_vehicles_home() -> None:
    plan = [item(16, frame=0, z=0.0, seq=0), item(22, seq=1)]
    got = stored_plan(plan, "ardupilot", (47.5, 8.5, 488.0))
    assert (got[0].x, got[0].y, got[0].z, got[0].frame) == (475000000, 85000000, 488.0, 0)


def test_px4_reformats_frames_yaw_and_drops_unused_params() -> None:
    got = stored_item(item(16, (1.0, 2.0, 3.0, -90.0), frame=3), "px4")
    assert got.frame == 6  # GLOBAL_RELATIVE_ALT_INT in INT mode
    assert (got.param1, got.param2, got.param3) == (1.0, 2.0, 0.0)  # pass radius ignored
    assert got.param4 == pytest.approx(270.0, abs=1e-3)  # wrap_2pi
    takeoff = stored_item(item(22, (15.0, 0, 0, NAN), frame=0), "px4")
    assert takeoff.frame == 5 and takeoff.param1 == 0.0 and math.isnan(takeoff.param4)
    speed = stored_item(item(178, (1.0, 12.0, -1.0, 0.0), frame=2), "px4")
    assert (speed.param1, speed.param2, speed.param3) == (1.0, 12.0, -1.0)


def test_px4_storage_is_idempotent() -> None:
    it = item(16, (1.0, 2.0, 3.0, 45.0))
    once = stored_item(it, "px4")
    assert stored_item(once, "px4") == once


def test_names_and_unknown_autopilot() -> None:
    assert (autopilot_name(3), autopilot_name(12), autopilot_name(0)) == (
        "ardupilot", "px4", None)
    with pytest.raises(ValueError, match="autopilot"):
        stored_item(item(16), "inav")
