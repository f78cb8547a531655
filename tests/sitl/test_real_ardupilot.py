"""Optional: the ArduPilot storage rules against a real ArduCopter SITL binary.

Runs only when ARDUPILOT_SITL names an ArduCopter SITL executable (e.g. build/sitl/bin/
arducopter of an ArduPilot checkout); skipped otherwise. The binary is started on
127.0.0.1 (`--serial0 udpclient`, no TCP listeners) in a temporary directory and stopped
by PID. Note that a stock ArduCopter SITL also binds its RC-input UDP port (5501 + 10 * I)
on all interfaces: give ARDUPILOT_SITL only where that is acceptable (or a build patched
to bind loopback).
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from mavplan.cli import main
from mission_planner.mission_builder import build_mission
from mission_planner.scenario import load_scenario
from mission_planner.wpl_file import write_wpl
from tests.conftest import free_udp_port

BINARY = os.environ.get("ARDUPILOT_SITL", "")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.timeout(300),
    pytest.mark.skipif(not (BINARY and os.access(BINARY, os.X_OK)),
                       reason="ARDUPILOT_SITL does not name an ArduCopter SITL executable"),
]


def test_upload_verify_passes_against_real_arducopter(tmp_path: Path, capsys) -> None:
    sc = load_scenario("small")
    build = build_mission(sc, 1, [(0, 2), (1, 3), (2, 3), (3, 4), (4, 4)], "ardupilot")
    wpl = tmp_path / "uav1.waypoints"
    write_wpl(wpl, build.items, build.home, "ardupilot")
    port = free_udp_port()
    lat, lon, _ = build.home
    proc = subprocess.Popen(
        [BINARY, "--model", "quad", "--speedup", "5", "-I", "7", "--wipe",
         "--home", f"{lat},{lon},488,0", "--serial0", f"udpclient:127.0.0.1:{port}",
         "--serial1", "none", "--serial2", "none"],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 240
        rc, out = 2, ""
        while time.monotonic() < end:  # NO_SPACE until the mission storage is up
            rc = main(["upload", str(wpl), "--connect", f"udpin:127.0.0.1:{port}",
                       "--verify", "--timeout", "20"])
            cap = capsys.readouterr()
            out = cap.out + cap.err
            if rc == 0 or "NO_SPACE" not in out:
                break
            time.sleep(2.0)
        assert rc == 0, out
        assert "verified" in out
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
