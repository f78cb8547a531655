"""Inputs that crashed a parser (found by fuzzing and review), now a defect or exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavplan.cli import main
from mission_planner.errors import MissionFileError
from mission_planner.mission_items import f32
from mission_planner.plan_file import parse_plan, scan_plan
from mission_planner.wpl_file import parse_wpl
from tests.fuzz import targets

HOME_ROW = "0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t0\t1"


def test_float32_overflow_reads_as_infinity() -> None:
    assert f32(1e39) == float("inf") and f32(-1e39) == float("-inf")
    assert f32(3.0) == 3.0


def test_wpl_param_beyond_float32_is_a_defect_not_a_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "big.waypoints"
    path.write_text(f"QGC WPL 110\n{HOME_ROW}\n1\t0\t3\t22\t1e39\t0\t0\t0\t47.1\t8.1\t20\t1\n")
    assert main(["check", str(path)]) == 2
    out = capsys.readouterr().out
    assert out.startswith("item 1 (line 3): param1 is infinite")
    assert parse_wpl(path.read_text()).items[0].param1 == float("inf")


def test_deeply_nested_plan_json_is_one_error_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "deep.plan"
    path.write_text("[" * 200_000)
    with pytest.raises(MissionFileError, match="nested too deeply"):
        parse_plan(path.read_text(), str(path))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nested too deeply" in err


def _plan_with(items: list[dict]) -> str:
    return json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
                    "hoverSpeed": 5, "plannedHomePosition": [47.0, 8.0, 400.0],
                    "items": items},
        "geoFence": {"version": 2, "polygons": [], "circles": []},
        "rallyPoints": {"version": 2, "points": []}})


def test_do_jump_with_null_target_is_a_defect() -> None:
    wp = {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
          "doJumpId": 1, "params": [0, 0, 0, None, 47.1, 8.1, 20]}
    jump = {"type": "SimpleItem", "command": 177, "frame": 2, "autoContinue": True,
            "doJumpId": 2, "params": [None, 1, 0, 0, 0, 0, 0]}
    text = _plan_with([wp, jump])
    scan = scan_plan(text, "j.plan")  # NaN target: no crash (int(nan) used to raise)
    assert len(scan.data.mission) == 2
    targets.TARGETS["plan_file"](text.encode())


def test_huge_integer_fields_in_a_plan_are_defects() -> None:
    wp = {"type": "SimpleItem", "command": 10**30, "frame": 3, "autoContinue": True,
          "doJumpId": 1, "params": [0, 0, 0, 0, 47.1, 8.1, 1e300]}
    scan = scan_plan(_plan_with([wp]), "h.plan")
    assert [d.field for d in scan.defects] == ["command"]
    assert scan.data.mission[0].z == float("inf")
