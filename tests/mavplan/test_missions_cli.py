"""`mavplan convert`, `mavplan check` and the per-UAV files of `mavplan plan`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mavplan.cli import main
from mavplan.commands.missions import write_mission_outputs
from mission_planner.mission_builder import build_mission
from mission_planner.plan_file import make_plan, read_plan, write_plan
from mission_planner.scenario import load_scenario
from mission_planner.wpl_file import read_wpl, write_wpl
from tests.mission_planner.test_mission_builder import PATH, make_scenario

REPO = Path(__file__).resolve().parents[2]


def good_plan(tmp_path: Path, autopilot: str = "px4") -> Path:
    b = build_mission(make_scenario(), 1, PATH, autopilot)
    path = tmp_path / "good.plan"
    write_plan(path, make_plan(b.items, b.home, autopilot))
    return path


def broken_wpl(tmp_path: Path) -> Path:
    """A PX4 WPL with three defects: NaN param1 (item 2), frame 3 DO_CHANGE_SPEED (item 1),
    and lat = lon = 0 on a waypoint (item 3)."""
    b = build_mission(make_scenario(), 1, PATH, "px4")
    path = tmp_path / "broken.waypoints"
    write_wpl(path, b.items, b.home)
    lines = path.read_text().splitlines()
    row = lambda i: lines[i + 2].split("\t")  # noqa: E731  (header + home row)
    r1, r2, r3 = row(1), row(2), row(3)
    r1[2] = "3"
    r2[4] = "nan"
    r3[8], r3[9] = "0.0000000", "0.0000000"
    for i, r in ((1, r1), (2, r2), (3, r3)):
        lines[i + 2] = "\t".join(r)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_check_ok_prints_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = good_plan(tmp_path)
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and out[0].startswith("OK: ") and "px4" in out[0]


def test_check_lists_each_defect_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = broken_wpl(tmp_path)
    assert main(["check", str(path), "--autopilot", "px4"]) == 2
    out = capsys.readouterr().out.splitlines()
    problems = [ln for ln in out if ln.startswith("item ")]
    assert len(problems) == 3
    # numbered by WPL row (row 0 = home), not by PX4 seq
    assert [p.split(":")[0] for p in problems] == ["item 2 (line 4)", "item 3 (line 5)",
                                                   "item 4 (line 6)"]


def test_check_ardupilot_wants_takeoff_at_seq_1(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    path = good_plan(tmp_path, "px4")
    assert main(["check", str(path), "--autopilot", "ardupilot"]) == 0  # home is inserted
    b = build_mission(make_scenario(), 1, PATH, "ardupilot")
    wpl = tmp_path / "a.waypoints"
    write_wpl(wpl, [b.items[0]] + [it.with_seq(it.seq - 1) for it in b.items[2:]], b.home,
              "ardupilot")
    capsys.readouterr()
    assert main(["check", str(wpl), "--autopilot", "ardupilot"]) == 2
    out = capsys.readouterr().out
    assert "item 1 (line 3): ArduPilot needs NAV_TAKEOFF" in out


def test_check_short_row_is_a_defect_of_its_item(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t3\tX\n")
    assert main(["check", str(path)]) == 2
    out = capsys.readouterr()
    assert out.err == ""
    assert out.out.splitlines()[0].startswith("item 1 (line 3): expected 12 tab-separated")


def test_check_survey_plan_is_refused(shared_file: Any,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    path = shared_file("data/qgc/qgroundcontrol_sample_with_survey.plan")
    assert main(["check", str(path)]) == 2
    out = capsys.readouterr().out
    assert "ComplexItem 'survey'" in out and "Traceback" not in out


def test_check_subprocess_exit_code_and_no_traceback(tmp_path: Path) -> None:
    exe = Path(sys.executable).parent / "mavplan"
    if not exe.exists():
        exe = REPO / ".venv" / "bin" / "mavplan"
    broken = broken_wpl(tmp_path)
    garbage = tmp_path / "garbage.plan"
    garbage.write_text("{ not json")
    for path in (broken, garbage):
        proc = subprocess.run([str(exe), "check", str(path)], capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2
        assert "Traceback" not in proc.stderr + proc.stdout
    proc = subprocess.run([str(exe), "check", str(garbage)], capture_output=True, text=True,
                          timeout=60)
    assert proc.stderr.strip().startswith("mavplan: error: ") and str(garbage) in proc.stderr


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_convert_plan_to_wpl_and_back(tmp_path: Path, autopilot: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    s = make_scenario()
    b = build_mission(s, 1, PATH, autopilot)
    from mission_planner.geofence import build_fence
    fence = build_fence(s, [(3, 4), (4, 4)])
    plan = tmp_path / "m.plan"
    write_plan(plan, make_plan(b.items, b.home, autopilot, fence))
    wpl = tmp_path / "m.waypoints"
    assert main(["convert", str(plan), str(wpl)]) == 0
    assert read_wpl(wpl, autopilot).items == b.items
    assert read_wpl(tmp_path / "m.fence.waypoints").items == fence
    back = tmp_path / "back.plan"
    assert main(["convert", str(wpl), str(back), "--autopilot", autopilot]) == 0
    assert read_plan(back).mission == b.items
    out = capsys.readouterr().out
    assert "m.fence.waypoints" in out


def test_convert_rejects_unknown_extension(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    plan = good_plan(tmp_path)
    assert main(["convert", str(plan), str(tmp_path / "out.gpx")]) == 2
    assert "out.gpx" in capsys.readouterr().err


def test_convert_missing_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["convert", str(tmp_path / "nope.plan"), str(tmp_path / "o.waypoints")]) == 2
    assert "nope.plan" in capsys.readouterr().err


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_write_mission_outputs(tmp_path: Path, autopilot: str,
                               capsys: pytest.CaptureFixture[str]) -> None:
    s = load_scenario("small")
    paths = {}
    for u in s.fleet.uavs:
        (x0, y0), (x1, y1) = u.start, u.goal
        path = [(x, y0) for x in range(x0, x1 + 1)]
        step = 1 if y1 >= y0 else -1
        path += [(x1, y) for y in range(y0 + step, y1 + step, step)]
        paths[u.id] = path
    occupied = [(8, 8), (8, 9), (3, 5)]
    files = write_mission_outputs(s, paths, occupied, tmp_path / "out", autopilot)
    names = sorted(p.name for p in files)
    want = sorted(f"uav{u.id}.{ext}" for u in s.fleet.uavs
                  for ext in ("plan", "waypoints", "fence.waypoints"))
    assert names == want
    for u in s.fleet.uavs:
        plan = tmp_path / "out" / f"uav{u.id}.plan"
        doc = json.loads(plan.read_text())
        assert doc["mission"]["firmwareType"] == (12 if autopilot == "px4" else 3)
        assert len(doc["geoFence"]["polygons"]) == 2
        capsys.readouterr()
        assert main(["check", str(plan)]) == 0
        assert main(["check", str(tmp_path / "out" / f"uav{u.id}.fence.waypoints"),
                     "--autopilot", autopilot]) == 0


def test_convert_of_unwritable_values_is_an_error_not_a_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    b = build_mission(make_scenario(), 1, PATH, "px4")
    wpl = tmp_path / "inf.waypoints"
    write_wpl(wpl, b.items, b.home)
    wpl.write_text(wpl.read_text().replace("\t60.0\t", "\tinf\t", 1))
    assert main(["check", str(wpl)]) == 2
    assert "z is infinite" in capsys.readouterr().out
    out = tmp_path / "inf.plan"
    assert main(["convert", str(wpl), str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mavplan: error: ") and "infinite" in err and not out.exists()
