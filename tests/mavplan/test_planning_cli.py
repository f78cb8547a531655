"""`mavplan scenarios | plan | simulate` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mavplan.cli import main

BAD_BASE = """name = "bad"
[grid]
nx = 10
ny = 8
cell_size_m = 25.0
origin_lat = 47.0
origin_lon = 8.0
[threat]
n_hostile = 2
agents = [[3, 3]]
[fleet]
altitude_m = 50.0
speed_mps = 10.0
[[fleet.uav]]
id = 1
start = [0, 0]
goal = GOAL
"""


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mavplan", *args], capture_output=True,
                          text=True, timeout=120)


def test_scenarios_lists_bundled(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "small" in out and "large" in out


def test_plan_json_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "small", "--w", "0.5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scenario"] == "small" and doc["psi"] > 0
    u = doc["uavs"][0]
    assert {"id", "start", "goal", "w", "path", "length", "danger_sum", "cost",
            "safety"} <= set(u)
    assert u["w"] == 0.5 and u["path"][0] == u["start"] and u["path"][-1] == u["goal"]


def test_plan_bound_lists_candidates(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "paper", "--bound", "1.1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["bound"] == 1.1
    for u in doc["uavs"]:
        assert u["w"] in u["candidates"] and 0.0 in u["candidates"]
        assert u["length"] <= u["budget"] + 1e-9


def test_plan_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "paper"]) == 0
    out = capsys.readouterr().out
    assert "danger sum" in out and len(out.splitlines()) == 3 + 10


def test_simulate_json_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "small", "--w", "1", "--w", "0", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["w"] for r in doc["runs"]] == [1.0, 0.0]
    u = doc["runs"][0]["uavs"][0]
    assert {"id", "arrived", "lost", "path", "distance_cells", "distance_m",
            "prior_danger_sum", "posterior_danger_sum", "time_ratio", "safety_final",
            "safety_truth", "replans"} <= set(u)
    assert "mean" in doc["runs"][0]


def test_simulate_table_and_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "small", "--bound", "1.2", "--figures", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "bound 1.2" in out and "posterior sum" in out
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) == 2 and all(p.startswith("small_") for p in pngs)
    assert all((tmp_path / p).read_bytes()[:4] == b"\x89PNG" for p in pngs)


@pytest.mark.parametrize(("text", "field"), [
    (BAD_BASE.replace("GOAL", "[9, 7]").replace("[grid]", "[grid]\ncolour = 1"), "grid.colour"),
    (BAD_BASE.replace("GOAL", "[10, 7]"), "fleet.uav[0].goal"),
    (BAD_BASE.replace("GOAL", "[0, 0]"), "fleet.uav[0].goal"),
    (BAD_BASE.replace("GOAL", "[9, 7]") + "[planner]\nw = 2.0\n", "planner.w"),
    (BAD_BASE.replace("GOAL", "[9, 7]") + "[planner]\nbound = 0.5\n", "planner.bound"),
    (BAD_BASE.replace("GOAL", "[9, 7"), "malformed TOML"),
    (BAD_BASE.replace("GOAL", "[9, 7]") + "[planner]\nsearch = \"fast\"\n", "planner.search"),
])
def test_bad_scenario_exit_2_one_line(tmp_path: Path, text: str, field: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    res = run_cli("plan", str(f))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert str(f) in lines[0] and field in lines[0]
    assert res.stdout == ""


@pytest.mark.parametrize(("flags", "needle"), [
    (["--w", "1.5"], "--w"), (["--bound", "0.8"], "--bound"), (["--psi", "-1"], "--psi"),
    (["--search", "dijkstra"], "--search")])
def test_bad_flags_exit_2(flags: list[str], needle: str,
                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "small", *flags]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_plan_out_writes_missions(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "missions"
    assert main(["plan", "paper", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert "plan.json" in names
    assert {f"uav{i}.plan" for i in range(1, 11)} <= names
    assert {f"uav{i}.waypoints" for i in range(1, 11)} <= names
    assert "uav1.fence.waypoints" in names        # the intel knows one occupied cell
    assert not any(p.name.startswith(".mavplan-") for p in tmp_path.iterdir())


# --------------------------------------------------------------------------- plan --out

# MAV_CMD numbers and QGroundControl firmwareType values, as the files must carry them
# (mavlink.io common.xml; QGC's MAV_AUTOPILOT codes: 12 PX4, 3 ArduPilot)
NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 21, 22, 178
FIRMWARE = {"px4": 12, "ardupilot": 3}


def _cell_of(lat: float, lon: float, scenario) -> tuple[int, int]:
    """The grid cell of a point, by pyproj.Geod from the grid corner (heading 0 grids)."""
    from pyproj import Geod

    g = scenario.grid
    assert g.heading_deg == 0.0
    az, _, dist = Geod(ellps="WGS84").inv(g.origin_lon, g.origin_lat, lon, lat)
    import math

    east, north = dist * math.sin(math.radians(az)), dist * math.cos(math.radians(az))
    return int(east // g.cell_size_m), int(north // g.cell_size_m)


def _on_segment(a: tuple[int, int], b: tuple[int, int], c: tuple[int, int]) -> bool:
    """c lies on the straight 8-connected run from a to b."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = max(abs(dx), abs(dy))
    if n == 0:
        return c == a
    if not (abs(dx) in (0, n) and abs(dy) in (0, n)):
        return False
    return any((a[0] + k * dx // n, a[1] + k * dy // n) == c for k in range(n + 1))


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_plan_out_files_fly_the_planned_paths(autopilot: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    from mission_planner.scenario import load_scenario

    sc = load_scenario("small")
    assert main(["plan", "small", "--json"]) == 0
    planned = {u["id"]: [tuple(c) for c in u["path"]]
               for u in json.loads(capsys.readouterr().out)["uavs"]}
    assert all(len(p) > 2 for p in planned.values())
    out = tmp_path / "m"
    assert main(["plan", "small", "--out", str(out), "--autopilot", autopilot]) == 0
    doc = json.loads((out / "plan.json").read_text("utf-8"))
    assert {u["id"]: [tuple(c) for c in u["path"]] for u in doc["uavs"]} == planned
    for uid, path in planned.items():
        plan = json.loads((out / f"uav{uid}.plan").read_text("utf-8"))["mission"]
        assert plan["firmwareType"] == FIRMWARE[autopilot]
        items = plan["items"]
        cmds = [it["command"] for it in items]
        assert cmds[:2] == [NAV_TAKEOFF, DO_CHANGE_SPEED] and cmds[-1] == NAV_LAND
        assert set(cmds[2:-1]) == {NAV_WAYPOINT}
        assert items[1]["params"][1] == sc.uav(uid).speed_mps
        cells = [_cell_of(it["params"][4], it["params"][5], sc) for it in items
                 if it["command"] != DO_CHANGE_SPEED]
        assert cells[0] == path[0] and cells[-1] == path[-1] == cells[-2]
        assert all(it["params"][6] == sc.fleet.altitude_m for it in items
                   if it["command"] in (NAV_TAKEOFF, NAV_WAYPOINT))
        # every waypoint is a cell of the path, in order, and the path runs straight
        # from one waypoint to the next
        idx = [path.index(c) for c in cells[:-1]]
        assert idx == sorted(idx) and idx[-1] == len(path) - 1
        for i, j in zip(idx, idx[1:], strict=False):
            assert all(_on_segment(path[i], path[j], path[k]) for k in range(i, j + 1))
        home = plan["plannedHomePosition"]
        assert _cell_of(home[0], home[1], sc) == path[0]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_plan_out_waypoints_file_matches_the_plan(autopilot: str, tmp_path: Path) -> None:
    out = tmp_path / "m"
    assert main(["plan", "small", "--out", str(out), "--autopilot", autopilot]) == 0
    items = json.loads((out / "uav2.plan").read_text("utf-8"))["mission"]["items"]
    lines = (out / "uav2.waypoints").read_text("utf-8").splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [line.split("\t") for line in lines[1:]]
    assert [int(r[0]) for r in rows] == list(range(len(items) + 1))  # home row, then items
    assert [int(r[3]) for r in rows[1:]] == [it["command"] for it in items]
    for r, it in zip(rows[1:], items, strict=True):
        if it["command"] != DO_CHANGE_SPEED:
            assert float(r[8]) == pytest.approx(it["params"][4], abs=1e-7)
            assert float(r[9]) == pytest.approx(it["params"][5], abs=1e-7)
    # which row is current says the flavour: ArduPilot's seq 0 is home, PX4's the takeoff
    current = [int(r[1]) for r in rows]
    assert current == ([1] + [0] * len(items) if autopilot == "ardupilot"
                       else [0, 1] + [0] * (len(items) - 1))
@pytest.mark.parametrize("command", ["plan", "replan"])
def test_bad_search_flag_exit_2_one_line(command: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "small", "--search", "astar"]) == 2
    err = capsys.readouterr().err
    assert "--search" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("search", ["sweep", "larac", "exact"])
def test_plan_json_reports_the_search(search: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "small", "--bound", "1.3", "--search", search, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["search"] == search
    for u in doc["uavs"]:
        assert u["search"] == search and u["searches"] >= 1
        assert u["length"] <= u["budget"] + 1e-9
        if search == "sweep":
            assert u["lower_bound"] is None and u["gap"] is None
        else:
            assert u["lower_bound"] <= u["risk"] + 1e-12 and u["gap"] >= 0.0
        if search == "exact":
            assert u["gap"] == 0.0


def test_larac_is_never_riskier_than_the_sweep_on_paper(
        capsys: pytest.CaptureFixture[str]) -> None:
    docs = {}
    for search in ("sweep", "larac"):
        assert main(["plan", "paper", "--bound", "1.2", "--search", search, "--json"]) == 0
        docs[search] = json.loads(capsys.readouterr().out)
    for s, la in zip(docs["sweep"]["uavs"], docs["larac"]["uavs"], strict=True):
        assert la["danger_sum"] <= s["danger_sum"] + 1e-9


def test_exact_on_a_large_grid_is_refused_in_one_line(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "large", "--search", "exact"]) == 2
    err = capsys.readouterr().err
    assert "search exact" in err and len(err.strip().splitlines()) == 1


def test_simulate_shows_progress_on_stderr_once_it_runs_long(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from mavplan.commands import planning

    monkeypatch.setattr(planning._Progress, "PROGRESS_AFTER_S", 0.0)
    monkeypatch.setattr(planning._Progress, "PROGRESS_EVERY_S", 0.0)
    assert main(["simulate", "small", "--json"]) == 0
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert any("UAVs done" in line for line in lines) and "done in" in lines[-1]
    assert json.loads(captured.out)["runs"][0]["search"] == "larac"
