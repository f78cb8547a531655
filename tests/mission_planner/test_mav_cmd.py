"""The core's MAVLink constants (mav_cmd.py, mission_items.py) equal the dialect's, and
each is defined once in the product."""

from __future__ import annotations

import ast

import pytest

from mavlink_bridge.dialect import mavlink
from mission_planner import mav_cmd, mission_items
from tests.conftest import REPO

ARDUPILOT_ONLY = {"MAV_CMD_NAV_ALTITUDE_WAIT": 83, "MAV_CMD_DO_SET_RESUME_REPEAT_DIST": 215}


def test_every_mav_cmd_equals_the_dialects() -> None:
    names = [n for n in vars(mav_cmd) if n.startswith("MAV_CMD_")]
    assert len(names) > 50
    for n in names:
        expected = ARDUPILOT_ONLY[n] if n in ARDUPILOT_ONLY else getattr(mavlink, n)
        assert getattr(mav_cmd, n) == expected, n


@pytest.mark.parametrize("prefix", ["CMD_", "FRAME_", "MISSION_TYPE_", "MAV_AUTOPILOT_",
                                    "MAV_TYPE_"])
def test_mission_item_constants_equal_the_dialects(prefix: str) -> None:
    for n, value in vars(mission_items).items():
        if not n.startswith(prefix) or not isinstance(value, int):
            continue
        dialect = n if n.startswith("MAV_") else {"CMD_": "MAV_CMD_", "FRAME_": "MAV_FRAME_",
                                                   "MISSION_TYPE_": "MAV_MISSION_TYPE_"}[
            prefix] + n[len(prefix):]
        assert getattr(mavlink, dialect) == value, n


def test_mav_autopilot_ardupilotmega_is_defined_once() -> None:
    where = []
    for pkg in ("mission_planner", "mavlink_bridge", "sitl", "mavplan"):
        for f in (REPO / pkg).rglob("*.py"):
            if "generated" in f.parts:
                continue
            for node in ast.walk(ast.parse(f.read_text("utf-8"))):
                if isinstance(node, ast.Assign) and any(
                        isinstance(t, ast.Name) and t.id == "MAV_AUTOPILOT_ARDUPILOTMEGA"
                        for t in node.targets):
                    where.append(f.relative_to(REPO).as_posix())
    assert where == ["mission_planner/mission_items.py"]
