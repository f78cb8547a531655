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


def _keys_sorted(v: object) -> bool:
    if isinstance(v, dict):
        return list(v) == sorted(v) and all(_keys_sorted(x) for x in v.values())
    if isinstance(v, list):
        return all(_keys_sorted(x) for x in v)
    return True


def test_written_keys_are_sorted_at_every_level() -> None:
    """Deterministic text: the same plan always gives the same bytes, keys sorted."""
    from mission_planner.plan_file import plan_to_json
    from tests.mission_planner.test_plan_file import item

    fence = [item(i, 5001, frame=0, mission_type=1, param1=3.0) for i in range(3)]
    text = plan_to_json(make_plan([item(0), item(1)], (47.0, 8.0, 0.0), fence=fence,
                                  rally=[item(0, 5100, mission_type=2)]))
    doc = json.loads(text)
    assert list(doc) == ["fileType", "geoFence", "groundStation", "mission", "rallyPoints",
                         "version"]
    assert _keys_sorted(doc)


def test_write_messages_without_a_file_name_say_plan() -> None:
    import pytest

    from mission_planner.errors import MissionFileError
    from mission_planner.plan_file import plan_to_json
    from tests.mission_planner.test_plan_file import item

    with pytest.raises(MissionFileError) as err:
        plan_to_json(make_plan([item(0), item(1, z=float("inf"))], (47.0, 8.0, 0.0)))
    assert str(err.value) == "<plan>: item 1: cannot write an infinite value (inf) into a .plan"


def test_ardupilot_jumps_to_every_seq_become_its_jump_id() -> None:
    """Seq 1 is the first written item (the home item, seq 0, is not written): doJumpId 1."""
    from mission_planner.plan_file import plan_to_json
    from tests.mission_planner.test_plan_file import item

    mission = [item(0, frame=0), item(1, 22, current=0), item(2), item(3),
               *(item(4 + k, 177, frame=2, current=0, param1=float(t), x=0, y=0, z=0.0)
                 for k, t in enumerate((1, 2, 3)))]
    doc = json.loads(plan_to_json(make_plan(mission, (47.0, 8.0, 0.0), "ardupilot")))
    jumps = [d["params"][0] for d in doc["mission"]["items"] if d["command"] == 177]
    assert jumps == [1, 2, 3]


def test_terrain_frames_are_written_with_the_terrain_altitude_mode() -> None:
    from mission_planner.plan_file import plan_to_json
    from tests.mission_planner.test_plan_file import item

    frames = (0, 3, 5, 6, 10, 11)  # GLOBAL, RELATIVE_ALT, GLOBAL_INT, ..._INT, TERRAIN_ALT(_INT)
    mission = [item(0), *(item(i + 1, frame=f, current=0) for i, f in enumerate(frames))]
    doc = json.loads(plan_to_json(make_plan(mission, (47.0, 8.0, 0.0))))
    # QGroundControl's AltitudeMode: 1 relative, 2 AMSL, 4 terrain frame
    assert [d["AltitudeMode"] for d in doc["mission"]["items"][1:]] == [2, 1, 2, 1, 4, 4]
