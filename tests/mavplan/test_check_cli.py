"""`mavplan check`: every defect once, numbered as the file numbers its items."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavplan.cli import main
from mavplan.commands.missions import write_mission_outputs
from mission_planner.mission_builder import build_mission
from mission_planner.plan_file import make_plan, write_plan
from mission_planner.scenario import load_scenario
from mission_planner.wpl_file import write_wpl
from tests.mission_planner.test_mission_builder import PATH, make_scenario


def ardupilot_wpl(tmp_path: Path) -> tuple[Path, list[list[str]]]:
    b = build_mission(make_scenario(), 1, PATH, "ardupilot")
    path = tmp_path / "ap.waypoints"
    write_wpl(path, b.items, b.home, "ardupilot")
    rows = [ln.split("\t") for ln in path.read_text().splitlines()[1:]]
    return path, rows


def save(path: Path, rows: list[list[str]]) -> None:
    path.write_text("QGC WPL 110\n" + "\n".join("\t".join(r) for r in rows) + "\n")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, list[str], str]:
    code = main(["check", *argv])
    out = capsys.readouterr()
    return code, out.out.splitlines(), out.err


def test_every_out_of_range_value_is_listed_with_its_row(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, rows = ardupilot_wpl(tmp_path)
    rows[1][8] = "123"        # latitude the reader accepts, the check refuses
    rows[3][9] = "999"        # longitude the reader cannot hold (beyond int32 degE7)
    save(path, rows)
    code, out, err = run(capsys, str(path))
    assert code == 2 and err == ""
    problems = out[:-1]
    assert len(problems) == 2
    assert problems[0].startswith("item 1 (line 3): latitude 123.0000000 outside [-90, 90]")
    assert problems[1].startswith("item 3 (line 5): field LON: out of range: '999'")
    assert out[-1].endswith("2 problem(s) for ardupilot")


def test_unreadable_values_become_defects_and_the_rest_is_checked(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, rows = ardupilot_wpl(tmp_path)
    rows[2][4] = "fast"                 # P1 not a number
    rows[3] = rows[3][:7]               # wrong column count
    rows[4][3] = "16.5"                 # COMMAND not an integer
    rows[5][3] = "31337"                # unknown command
    rows[6][10] = "nan"                 # altitude NaN: a check rule, not a read error
    save(path, rows)
    code, out, _ = run(capsys, str(path))
    assert code == 2
    problems = out[:-1]
    assert [p.split(" (")[0] for p in problems] == [f"item {i}" for i in (2, 3, 4, 5, 6)]
    assert "field P1: not a number: 'fast'" in problems[0]
    assert "expected 12 tab-separated fields" in problems[1] and "got 7" in problems[1]
    assert "field COMMAND: not an integer: '16.5'" in problems[2]
    assert "command 31337 is not supported by ArduPilot" in problems[3]
    assert "z is NaN" in problems[4]


def test_wpl_defaults_to_ardupilot_rules_and_row_numbers(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, rows = ardupilot_wpl(tmp_path)
    code, out, _ = run(capsys, str(path))
    assert code == 0 and out[0].startswith("OK: ") and out[0].endswith("valid for ardupilot")
    rows[1][8] = "123"
    save(path, rows)
    _, out, _ = run(capsys, str(path))
    assert out[0].startswith("item 1 (line 3): latitude 123")  # row 1, not "item 0"
    assert not any("current=1" in ln for ln in out)


def test_px4_rules_on_a_wpl_keep_row_numbers_and_row_0_current(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    b = build_mission(make_scenario(), 1, PATH, "px4")
    path = tmp_path / "px4.waypoints"
    write_wpl(path, b.items, b.home, "px4")
    assert run(capsys, str(path), "--autopilot", "px4")[0] == 0
    rows = [ln.split("\t") for ln in path.read_text().splitlines()[1:]]
    rows[0][1], rows[1][1] = "1", "0"   # the file marks its home row current
    rows[3][8] = "123"
    save(path, rows)
    code, out, _ = run(capsys, str(path), "--autopilot", "px4")
    assert code == 2
    assert out[:-1] == ["item 3 (line 5): latitude 123.0000000 outside [-90, 90]"]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_files_written_by_plan_pass_check_with_default_rules(
        tmp_path: Path, autopilot: str, capsys: pytest.CaptureFixture[str]) -> None:
    s = load_scenario("small")
    u = s.fleet.uavs[0]
    (x0, y0), (x1, _) = u.start, u.goal
    paths = {u.id: [(x, y0) for x in range(x0, x1 + 1)]}
    write_mission_outputs(s, paths, [(8, 8), (3, 5)], tmp_path, autopilot)
    for name in (f"uav{u.id}.plan", f"uav{u.id}.fence.waypoints"):
        assert run(capsys, str(tmp_path / name))[0] == 0, name
    args = [] if autopilot == "ardupilot" else ["--autopilot", "px4"]
    code, out, _ = run(capsys, str(tmp_path / f"uav{u.id}.waypoints"), *args)
    assert code == 0, out
    assert out[0].endswith(f"valid for {autopilot}")


def test_plan_item_defects_are_listed_by_item_position(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    b = build_mission(make_scenario(), 1, PATH, "ardupilot")
    path = tmp_path / "m.plan"
    write_plan(path, make_plan(b.items, b.home, "ardupilot"))
    doc = json.loads(path.read_text())
    items = doc["mission"]["items"]
    items[0]["params"][4] = 123.0            # latitude out of range (checked)
    items[1]["params"] = [0, 0]              # wrong length
    items[2]["params"][5] = 9999.0           # longitude beyond what the reader holds
    items[3]["command"] = "waypoint"         # not a number
    doc["geoFence"]["polygons"] = [{"inclusion": True, "version": 1,
                                    "polygon": [[47.0, 8.0], [47.1, 8.0], [95.0, 8.1]]}]
    path.write_text(json.dumps(doc))
    code, out, err = run(capsys, str(path))
    assert code == 2 and err == ""
    problems = out[:-1]
    assert [p.split(":")[0] for p in problems] == [
        "item 0", "item 1", "item 2", "item 3",
        "fence item 2 (geoFence.polygons[0].polygon[2])"]
    assert "latitude 123.0000000 outside [-90, 90]" in problems[0]
    assert "mission.items[1].params: must be a list of 7 numbers" in problems[1]
    assert "mission.items[2].params[5]: longitude out of range" in problems[2]
    assert "mission.items[3].command: must be an integer" in problems[3]
    assert "latitude/longitude out of range" in problems[4]
    assert out[-1].endswith("for ardupilot")  # the file's firmwareType


def test_plan_firmware_type_chooses_the_rules(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    b = build_mission(make_scenario(), 1, PATH, "px4")
    path = tmp_path / "m.plan"
    write_plan(path, make_plan(b.items, b.home, "px4"))
    doc = json.loads(path.read_text())
    doc["mission"]["items"][2]["command"] = 18   # LOITER_TURNS: ArduPilot yes, PX4 no
    path.write_text(json.dumps(doc))
    code, out, _ = run(capsys, str(path))
    assert code == 2 and out[0].startswith("item 2: command 18 is not supported by PX4")


@pytest.mark.parametrize("content,message", [
    (b"\x00\xff\xfe binary", "cannot read"),
    (b"0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n", "expected header 'QGC WPL 110'"),
])
def test_unreadable_wpl_is_one_error_line(tmp_path: Path, content: bytes, message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "x.waypoints"
    path.write_bytes(content)
    code, out, err = run(capsys, str(path))
    assert code == 2 and out == []
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and message in lines[0]


def test_help_states_the_numbering(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["check", "--help"])
    text = capsys.readouterr().out
    assert "row index" in text and "mission.items" in text and "ardupilot for WPL" in text


def test_bad_autopilot_flag_is_one_line(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    path, _ = ardupilot_wpl(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["check", str(path), "--autopilot", "inav"])
    assert exc.value.code == 2
    assert "--autopilot" in capsys.readouterr().err
