"""`mavplan sitl` / `python -m sitl`: ports printed, status, clean stop on signals, errors."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import free_udp_block

pytestmark = [pytest.mark.slow, pytest.mark.timeout(60)]

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "sitl", "small", *args], cwd=ROOT, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_prints_ports_then_stops_cleanly_on_signal(sig: signal.Signals) -> None:
    base = free_udp_block(3)
    proc = _start("--speedup", "20", "--base-port", str(base), "--status-every", "0.2")
    assert proc.stdout is not None
    lines = [proc.stdout.readline() for _ in range(5)]
    for i in range(3):
        assert f"vehicle {i + 1} " in lines[i]
        assert f"127.0.0.1:{base + i} -> 127.0.0.1:{base - 40 + i}" in lines[i]
        assert f"sysid {i + 1}" in lines[i]
    assert "3 vehicles" in lines[3] and lines[4].startswith("t=")
    os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "stopped:" in out
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", base))  # the sockets were closed
    s.close()


def test_mavplan_sitl_runs_for_a_duration() -> None:
    base = free_udp_block(3)
    res = subprocess.run([sys.executable, "-m", "mavplan", "sitl", "small", "--speedup", "50",
                          "--duration", "20", "--base-port", str(base), "--model", "quad"],
                         cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    assert "stopped: t=    20.0s" in res.stdout


def test_a_duration_shorter_than_one_physics_step_still_stops() -> None:
    base = free_udp_block(3)
    res = subprocess.run([sys.executable, "-m", "mavplan", "sitl", "small", "--duration",
                          "0.01", "--base-port", str(base)],
                         cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    assert "stopped: t=     0.0s" in res.stdout and "armed 0" in res.stdout


def test_bad_flags_and_busy_ports_are_one_line_errors() -> None:
    res = subprocess.run([sys.executable, "-m", "mavplan", "sitl", "small", "--speedup", "0"],
                         cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=30)
    assert res.returncode == 2 and "--speedup" in res.stderr
    base = free_udp_block(3)
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", base + 1))
    try:
        res = subprocess.run([sys.executable, "-m", "mavplan", "sitl", "small", "--base-port",
                              str(base)], cwd=ROOT, env=ENV, capture_output=True, text=True,
                             timeout=30)
    finally:
        blocker.close()
    assert res.returncode == 2 and "--base-port" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1



def test_lockstep_with_no_agent_stops_after_the_duration_in_wall_seconds() -> None:
    """Lockstep holds simulated time at step 0 until an agent acknowledges; with none
    connected --duration stops the run after that many wall-clock seconds (it used to
    run until killed: the timeout below)."""
    base = free_udp_block(3)
    res = subprocess.run([sys.executable, "-m", "mavplan", "sitl", "small", "--lockstep",
                          "--duration", "0.3", "--base-port", str(base)],
                         cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    assert "lockstep" in res.stdout and "stopped: t=     0.0s" in res.stdout


@pytest.mark.parametrize(("flag", "adaptive"), [([], True), (["--retry", "px4"], False),
                                                (["--retry", "adaptive"], True)])
def test_retry_flag_reaches_every_vehicles_mission_server(flag: list[str],
                                                          adaptive: bool) -> None:
    """--retry px4 gives every PX4 vehicle PX4's fixed 250 ms re-request timer, through
    the FleetOptions the SITL builds from its flags."""
    from dataclasses import replace

    from mission_planner.scenario import load_scenario
    from sitl.cli import build_parser, options_from_args
    from sitl.fleet import Fleet

    args = build_parser().parse_args(["small", *flag])
    scenario = load_scenario(args.scenario)
    opts = options_from_args(args, len(scenario.fleet.uavs))
    assert opts.adaptive_retry is adaptive
    fleet = Fleet(scenario, replace(opts, local_ports=(0,) * len(scenario.fleet.uavs)))
    try:
        servers = [v.server for v in fleet.vehicles]
        assert len(servers) == 3
        assert all(s.adaptive_retry is adaptive for s in servers)
        for s in servers:  # one quick round trip measured: only the adaptive timer uses it
            s.rtt.sample(0.01)
        assert all((s.retry_period < 0.25) is adaptive for s in servers)
    finally:
        fleet.close()


def test_bad_retry_timer_is_a_one_line_error(capsys) -> None:
    from sitl.cli import main

    assert main(["small", "--retry", "fast"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["sitl: error: --retry fast: choose from adaptive, px4"]
