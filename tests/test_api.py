"""The public API: the README's example runs, docs/api.md's examples run, every `__all__`
name resolves, and importing a package stays cheap."""

from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO, free_udp_block


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def readme_example() -> str:
    text = (REPO / "README.md").read_text("utf-8")
    return python_blocks(text[text.index("## Python API"):])[0]


def api_doc_blocks() -> list[str]:
    return python_blocks((REPO / "docs" / "api.md").read_text("utf-8"))


def test_readme_example_is_ten_lines_and_docs_api_has_the_same() -> None:
    code = readme_example()
    assert len(code.strip().splitlines()) == 10
    assert api_doc_blocks()[0] == code


def test_readme_example_writes_the_plans_and_simulates(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    monkeypatch.chdir(tmp_path)
    ns: dict[str, object] = {}
    exec(compile(readme_example(), "README.md", "exec"), ns)  # noqa: S102 - our own example
    import mission_planner as mp

    scenario = mp.load_scenario("small")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f"uav{u.id}.plan" for u in scenario.fleet.uavs)
    path = mp.plan_fleet(scenario).paths[1]
    assert ns["back"].mission == mp.build_mission(scenario, 1, path, "px4").items  # type: ignore[attr-defined]
    run = ns["run"]
    assert isinstance(run, mp.RunResult) and run.config.planner.bound == 1.3
    arrived = sum(u.arrived for u in run.uavs)
    assert capsys.readouterr().out.startswith(f"{arrived} UAVs arrived, safety ")


@pytest.mark.slow
def test_docs_api_upload_example_runs_against_the_sitl() -> None:
    code = api_doc_blocks()[1]
    n = 3  # the UAVs of `small`
    local, remote = free_udp_block(n), free_udp_block(n)
    code = code.replace("24580", str(local)).replace("24540", str(remote))
    exec(compile(code, "docs/api.md", "exec"), {})  # noqa: S102 - asserts inside


@pytest.mark.parametrize("package", ["mission_planner", "mavlink_bridge", "sitl"])
def test_every_exported_name_resolves(package: str) -> None:
    mod = importlib.import_module(package)
    assert mod.__all__ and len(set(mod.__all__)) == len(mod.__all__)
    for name in mod.__all__:
        assert getattr(mod, name) is not None, name
    assert set(mod.__all__) <= set(dir(mod))
    with pytest.raises(AttributeError, match="no_such_name"):
        mod.no_such_name  # noqa: B018


def test_the_simulate_submodule_does_not_hide_the_function() -> None:
    import mission_planner
    import mission_planner.simulate as _  # noqa: F401  (the submodule, imported again)
    from mission_planner import simulate
    from mission_planner.simulate import simulate as kernel

    assert simulate is kernel and callable(mission_planner.simulate)


PROBE = ("import json, sys; import mission_planner, mavlink_bridge, sitl; "
         "print(json.dumps(sorted(sys.modules)))")


def test_importing_the_packages_loads_neither_numba_nor_the_dialect() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         timeout=120, check=True, cwd=REPO,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    mods = set(json.loads(out.stdout))
    assert "numba" not in mods
    assert "mavlink_bridge.dialect" not in mods
    assert "pymavlink" not in mods
