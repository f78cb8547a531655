"""plan_file.py's fallbacks and defaults, value by value: what a lenient read puts in place
of an unreadable value, and what `make_plan` fills in when not told."""

from __future__ import annotations

import json

from mission_planner.mission_items import MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR
from mission_planner.plan_file import make_plan, scan_plan
from tests.mission_planner.test_plan_file import minimal_plan, wp


def test_an_unreadable_item_is_no_jump_target() -> None:
    """The placeholder of an item that could not be read has no doJumpId: a DO_JUMP to
    id 1 finds nothing, even though the placeholder stands first."""
    jump = {"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 2,
            "params": [1, 1, 0, 0, 0, 0, 0]}
    for bad in ("not an object", {"type": "Waypoint"}):
        scan = scan_plan(json.dumps(minimal_plan([bad, jump])), "p.plan")
        assert [str(d) for d in scan.defects][-1] == (
            "mission.items[1].params[0]: DO_JUMP target doJumpId 1 does not exist")
        assert scan.data.mission[1].param1 == 1.0  # left as written


def test_unreadable_plan_values_fall_back_to_qgcs_defaults() -> None:
    doc = minimal_plan([wp(1)])
    doc["mission"].update(vehicleType="quad", cruiseSpeed="fast", hoverSpeed=[5])
    scan = scan_plan(json.dumps(doc), "p.plan")
    d = scan.data
    assert (d.vehicle_type, d.cruise_speed, d.hover_speed) == (MAV_TYPE_QUADROTOR, 15.0, 5.0)
    assert {x.where for x in scan.defects} == {
        "mission.vehicleType", "mission.cruiseSpeed", "mission.hoverSpeed"}


def test_make_plan_defaults() -> None:
    data = make_plan([], (47.0, 8.0, 400.0))
    assert (data.firmware_type, data.vehicle_type, data.cruise_speed, data.hover_speed) == (
        MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR, 15.0, 5.0)
    assert (data.mission, data.fence, data.rally) == ([], [], [])
    assert data.home == (47.0, 8.0, 400.0)


def test_integral_numbers_are_written_as_integers_below_2_to_the_53() -> None:
    """As QGroundControl writes them: 200.0 is `200`; from 2**53 on (where floats skip
    integers) a value stays a float; NaN is null."""
    from mission_planner.plan_file import _num

    assert [(v, type(v)) for v in (_num(200.0), _num(-107.0), _num(2.0**53 - 1))] == [
        (200, int), (-107, int), (2**53 - 1, int)]
    assert [(v, type(v)) for v in (_num(2.0**53), _num(-(2.0**53)), _num(0.5))] == [
        (2.0**53, float), (-(2.0**53), float), (0.5, float)]
    assert _num(float("nan")) is None


def test_whole_degrees_are_written_as_integers() -> None:
    from mission_planner.plan_file import _deg

    assert (_deg(470000000), type(_deg(470000000))) == (47, int)
    assert (_deg(-80000000), type(_deg(-80000000))) == (-8, int)
    assert (_deg(471234567), type(_deg(471234567))) == (47.1234567, float)
