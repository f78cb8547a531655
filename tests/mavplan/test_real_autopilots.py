"""Optional: the mission loop against real autopilot SITL binaries, when they are given.

ARDUPILOT_SITL names an ArduCopter SITL binary (ARDUPILOT_DEFAULTS optionally a defaults
file such as ArduPilot's copter.parm); PX4_SITL names a PX4 `px4_sitl_sih` build folder.
Skipped, saying why, otherwise. Every process is started here, on 127.0.0.1, and stopped
by PID.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mavlink_bridge.udp import udp_port_free
from mavplan.procs import free_port_blocks, stop_process
from mission_planner.geodesy import georef_for
from mission_planner.scenario import load_scenario
from tests.mavplan.loop_helpers import PY

pytestmark = pytest.mark.slow

SCENARIO = "small"


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[Any]]]:
    started: list[subprocess.Popen[Any]] = []
    yield started
    for p in reversed(started):
        stop_process(p)


def _starts() -> list[tuple[float, float]]:
    sc = load_scenario(SCENARIO)
    g = georef_for(sc.grid)
    return [g.cell_center(u.start) for u in sc.fleet.uavs]


def _run_daemon(tmp: Path, procs: list[subprocess.Popen[Any]], *args: str) -> dict[str, Any]:
    _, swarm = free_port_blocks(3)
    log = open(tmp / "replan.log", "w")  # noqa: SIM115 - closed with the process
    d = subprocess.Popen(PY + ["-v", "replan", SCENARIO, "--w", "0.5", "--exit-when-done",
                               "--swarm-port", str(swarm), "--report", str(tmp / "r.json"),
                               "--ready-timeout", "180", *args],
                         stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    procs.append(d)
    try:
        d.wait(timeout=900)
    except subprocess.TimeoutExpired:
        pytest.fail("daemon did not finish\n" + (tmp / "replan.log").read_text()[-4000:])
    doc: dict[str, Any] = json.loads((tmp / "r.json").read_text())
    return doc


@pytest.mark.skipif(not os.environ.get("ARDUPILOT_SITL"),
                    reason="ARDUPILOT_SITL does not name an ArduCopter SITL binary")
def test_real_arducopter_fleet(tmp_path: Path, procs: list[subprocess.Popen[Any]]) -> None:
    binary = os.environ["ARDUPILOT_SITL"]
    defaults = os.environ.get("ARDUPILOT_DEFAULTS")
    base, _ = free_port_blocks(3)
    vehicles = []
    for i, (lat, lon) in enumerate(_starts()):
        port = base + i
        assert udp_port_free(port)
        work = tmp_path / f"uav{i + 1}"
        work.mkdir()
        cmd = [binary, "-S", "--model", "quad", "-I", str(i), "--sysid", str(i + 1),
               "--home", f"{lat:.7f},{lon:.7f},0,0", "--wipe",
               "--serial0", f"udpclient:127.0.0.1:{port}", "--serial1", "none",
               "--serial2", "none"]
        if defaults:
            cmd += ["--defaults", defaults]
        log = open(work / "sitl.log", "w")  # noqa: SIM115
        procs.append(subprocess.Popen(cmd, cwd=work, stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL))
        vehicles += ["--vehicle", f"{i + 1}=udpin:127.0.0.1:{port}"]
    rep = _run_daemon(tmp_path, procs, "--autopilot", "auto", *vehicles)
    assert [u["autopilot"] for u in rep["uavs"]] == ["ardupilot"] * 3
    assert all(u["done"] for u in rep["uavs"]), (tmp_path / "replan.log").read_text()[-4000:]
    assert len({json.dumps(sorted(u["belief"])) for u in rep["uavs"]}) == 1


@pytest.mark.skipif(not os.environ.get("PX4_SITL"),
                    reason="PX4_SITL does not name a PX4 px4_sitl_sih build folder")
def test_real_px4_sih_fleet(tmp_path: Path, procs: list[subprocess.Popen[Any]]) -> None:
    build = Path(os.environ["PX4_SITL"])
    if not all(udp_port_free(14540 + i) for i in range(3)):
        pytest.skip("PX4's API ports 14540..14542 are in use")
    for i, (lat, lon) in enumerate(_starts()):
        work = tmp_path / f"uav{i + 1}"
        work.mkdir()
        env = {**os.environ, "PX4_SIM_MODEL": "sihsim_quadx", "PX4_SIMULATOR": "sihsim",
               "PX4_HOME_LAT": f"{lat:.7f}", "PX4_HOME_LON": f"{lon:.7f}", "PX4_HOME_ALT": "0"}
        log = open(work / "px4.log", "w")  # noqa: SIM115
        procs.append(subprocess.Popen([str(build / "bin" / "px4"), "-i", str(i), "-d",
                                       str(build / "etc")], cwd=work, env=env, stdout=log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL))
    rep = _run_daemon(tmp_path, procs, "--autopilot", "auto", "--connect-base", "14540")
    assert [u["autopilot"] for u in rep["uavs"]] == ["px4"] * 3
    assert all(u["done"] for u in rep["uavs"]), (tmp_path / "replan.log").read_text()[-4000:]
    assert len({json.dumps(sorted(u["belief"])) for u in rep["uavs"]}) == 1
