"""`mavplan simulate` with a schedule of planner changes, as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mavplan.cli import main
from mission_planner.scenario import load_scenario

SMALL_WITH = """
[[planner.change]]
t_s = 6.0
w = 0.0
"""


def small_with_change(tmp_path: Path, text: str) -> Path:
    from importlib import resources

    base = resources.files("mission_planner.scenarios").joinpath("small.toml").read_text()
    head, sep, fleet = base.partition("\n[fleet]")
    f = tmp_path / "late.toml"
    f.write_text(head + "\n" + text + sep + fleet)
    return f


@pytest.mark.parametrize(("text", "field"), [
    ("[[planner.change]]\nt_s = 6.0\nw = 2.0\n", "planner.change[0].w"),
    ("[[planner.change]]\nt_s = 6.0\nw = 0.0\n[[planner.change]]\nt_s = -1\nw = 0\n",
     "planner.change[1].t_s"),
    ("[[planner.change]]\nt_s = 6.0\nuav = 9\nw = 0.0\n", "planner.change[0].uav"),
    ("[[planner.change]]\nt_s = 6.0\ncriterion = \"fast\"\n", "planner.change[0].criterion"),
])
def test_bad_change_is_one_line_naming_the_field_exit_2(tmp_path: Path, text: str,
                                                        field: str) -> None:
    f = small_with_change(tmp_path, text)
    r = subprocess.run([sys.executable, "-m", "mavplan", "simulate", str(f)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    lines = [x for x in r.stderr.splitlines() if "compiling search kernels" not in x]
    assert len(lines) == 1 and lines[0].startswith("mavplan: error: "), r.stderr
    assert f"late.toml: {field}: " in lines[0]


def test_simulate_prints_and_records_the_change(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    f = small_with_change(tmp_path, SMALL_WITH)
    assert main(["simulate", str(f), "--json"]) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    n = len(load_scenario("small").fleet.uavs)
    assert len(run["changes"]) == n
    assert {c["effect"] for c in run["changes"]} == {"bound 1.3 -> w 0"}
    assert main(["simulate", str(f), "--figures", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert "change at t = 6 s (bound 1.3 -> w 0): UAVs 1, 2, 3" in out
    assert (tmp_path / "fig" / "small_bound1.3_flown.png").stat().st_size > 0


def test_scenarios_lists_paper_late_with_its_change(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("paper-late"))
    assert line.endswith("w=1, 1 change in flight")


def test_flag_that_breaks_a_later_change_is_refused_before_the_run(tmp_path: Path) -> None:
    # small flies bound 1.3; "--w 0.5" drops the bound the change at 6 s wants to use
    f = small_with_change(tmp_path, "[[planner.change]]\nt_s = 6.0\nw = -1\n")
    r = subprocess.run([sys.executable, "-m", "mavplan", "simulate", str(f), "--w", "0.5"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines()[-1].startswith(
        f"mavplan: error: {f}: planner.change[0].w: -1 (use the bound) needs a bound")
