"""A quick CLI: --help and the file / transfer commands never import numba."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mavplan import cli
from mission_planner.mission_builder import build_mission
from mission_planner.plan_file import make_plan, write_plan
from tests.mission_planner.test_mission_builder import PATH, make_scenario

PROBE = """
import runpy, sys, json
sys.argv = ["mavplan", *json.loads(sys.argv[1])]
try:
    runpy.run_module("mavplan", run_name="__main__")
except SystemExit:
    pass
print("MODULES " + json.dumps(sorted(sys.modules)), file=sys.stderr)
"""


def modules_after(*argv: str) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(list(argv))],
                          capture_output=True, text=True, timeout=120)
    line = next(ln for ln in proc.stderr.splitlines() if ln.startswith("MODULES "))
    return set(json.loads(line[len("MODULES "):]))


def test_help_imports_no_numba_nor_the_dialect() -> None:
    mods = modules_after("--help")
    assert "mavplan.cli" in mods
    assert "numba" not in mods
    assert "mavlink_bridge.dialect" not in mods


@pytest.mark.parametrize("argv", [("check", "{plan}"), ("convert", "{plan}", "{out}"),
                                  ("upload", "--help"), ("download", "--help")])
def test_file_and_transfer_commands_import_no_numba(tmp_path: Path, argv: tuple[str, ...]) -> None:
    b = build_mission(make_scenario(), 1, PATH, "px4")
    plan = tmp_path / "m.plan"
    write_plan(plan, make_plan(b.items, b.home, "px4"))
    args = [a.format(plan=plan, out=tmp_path / "m.waypoints") for a in argv]
    mods = modules_after(*args)
    assert f"mavplan.commands.{'transfer' if argv[0] in ('upload', 'download') else 'missions'}" \
        in mods
    assert "numba" not in mods
    if argv[0] == "convert":
        assert (tmp_path / "m.waypoints").exists()


def test_lazy_help_lines_match_the_commands_own() -> None:
    full = cli.build_parser(everything=True)
    quick = cli.build_parser()

    def helps(parser: object) -> dict[str, str]:
        action = next(a for a in parser._actions  # type: ignore[attr-defined]
                      if a.__class__.__name__ == "_SubParsersAction")
        return {c.dest: c.help for c in action._choices_actions}

    assert helps(quick) == helps(full)
    assert set(helps(full)) >= {c for cmds in cli.LAZY_COMMANDS.values() for c in cmds}


def test_compile_notice_only_without_the_kernel_cache(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from mission_planner import search

    monkeypatch.setattr(search, "kernels_cached", lambda: False)
    assert cli.main(["plan", "small"]) == 0
    assert "compiling search kernels, first run only" in capsys.readouterr().err
    monkeypatch.setattr(search, "kernels_cached", lambda: True)
    assert cli.main(["plan", "small"]) == 0
    assert "compiling" not in capsys.readouterr().err
    monkeypatch.setattr(search, "kernels_cached", lambda: False)
    assert cli.main(["scenarios"]) == 0
    assert "compiling" not in capsys.readouterr().err


def test_kernels_cached_is_false_for_an_empty_numba_cache(tmp_path: Path) -> None:
    code = "from mission_planner.search import kernels_cached; print(kernels_cached())"
    env_empty = {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, env=env_empty, cwd=Path(__file__).resolve().parents[2])
    assert proc.stdout.strip() == "False", proc.stderr


def test_kernels_cached_once_the_kernels_are_compiled() -> None:
    from mission_planner.search import kernels_cached, warm_up

    warm_up()  # compiles into numba's cache, or loads from it
    assert kernels_cached()
