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
