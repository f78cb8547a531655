"""`mavplan demo` in lockstep on `small`: its outputs, and Table 2 equal to simulate."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mission_planner.plan_file import read_plan
from mission_planner.scenario import PlannerConfig, load_scenario
from mission_planner.simulate import RunConfig, simulate
from tests.mavplan.loop_helpers import free_port_blocks

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    out = tmp_path_factory.mktemp("demo") / "out"
    base, swarm = free_port_blocks(3)
    res = subprocess.run(
        [sys.executable, "-m", "mavplan", "demo", "small", "--w", "1", "--bound", "1.3",
         "--out", str(out), "--base-port", str(base), "--swarm-port", str(swarm)],
        capture_output=True, text=True, timeout=240)
    return out, res


@pytest.mark.xdist_group("demo")  # one worker runs the demo once for all three
def test_demo_runs_and_prints_table2(demo: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, res = demo
    assert res.returncode == 0, res.stderr + res.stdout
    assert "posterior sum" in res.stdout and "w=1" in res.stdout and "bound 1.3" in res.stdout


@pytest.mark.xdist_group("demo")  # one worker runs the demo once for all three
def test_demo_metrics_equal_simulate(demo: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, _ = demo
    doc = json.loads((out / "report.json").read_text())
    sc = load_scenario("small")
    configs = (RunConfig(PlannerConfig(w=1.0)), RunConfig(PlannerConfig(bound=1.3)))
    for run, cfg in zip(doc["runs"], configs, strict=True):
        sim = simulate(sc, cfg).to_json()
        assert run["uavs"] == sim["uavs"]
        assert run["mean"] == sim["mean"]
        assert run["beliefs_identical"]
        assert {"p50", "p95", "max"} <= set(run["replan_latency_ms"])
        assert run["messages"]["datagrams_per_observation"] > 0


@pytest.mark.xdist_group("demo")  # one worker runs the demo once for all three
def test_demo_writes_missions_figures_tlogs(
        demo: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, _ = demo
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 4
    plans = sorted((out / "missions" / "w1").glob("uav1_*.plan"))
    assert len(plans) >= 1
    first = read_plan(plans[0])
    assert first.mission[0].command == 22          # the first mission takes off
    tlogs = sorted((out / "tlogs" / "w1").glob("*.tlog"))
    assert len(tlogs) == 3
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlogs[0]))
    kinds = set()
    for _ in range(2000):
        m = log.recv_match()
        if m is None:
            break
        kinds.add(m.get_type())
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "TUNNEL"} <= kinds
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "HEARTBEAT", str(tlogs[0])], capture_output=True, text=True,
                          timeout=60)
    assert dump.returncode == 0 and "HEARTBEAT" in dump.stdout


def test_demo_ardupilot_with_emulated_sensing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    base, swarm = free_port_blocks(3)
    res = subprocess.run(
        [sys.executable, "-m", "mavplan", "demo", "small", "--w", "0.5", "--no-lockstep",
         "--autopilot", "ardupilot", "--sensor", "emulated", "--out", str(out),
         "--base-port", str(base), "--swarm-port", str(swarm)],
        capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr + res.stdout
    doc = json.loads((out / "report.json").read_text())
    (run,) = doc["runs"]
    assert all(u["arrived"] for u in run["uavs"]), run["uavs"]
    assert {(u["autopilot"], u["sensor"]) for u in run["per_uav"]} == {("ardupilot", "emulated")}
    assert run["beliefs_identical"]


def test_demo_bad_autopilot_list_exits_2() -> None:
    res = subprocess.run([sys.executable, "-m", "mavplan", "demo", "small", "--autopilot",
                          "px4,betaflight"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "--autopilot" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_demo_bad_jobs_exits_2() -> None:
    res = subprocess.run([sys.executable, "-m", "mavplan", "demo", "small", "--jobs", "0"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "--jobs" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_concurrent_configurations_get_disjoint_ports() -> None:
    from mavplan.demo import DemoOptions, demo_jobs, port_blocks

    sc = load_scenario("paper")
    cfgs = [RunConfig(PlannerConfig(w=w)) for w in (1.0, 0.5, 0.0)]
    cfgs.append(RunConfig(PlannerConfig(bound=1.2)))
    opts = DemoOptions("paper", sc, cfgs, Path("unused"), base_port=14580, swarm_port=15540)
    assert demo_jobs(opts) == 4
    blocks = port_blocks(opts, demo_jobs(opts))
    assert blocks[0] == (14580, 15540)
    n = len(sc.fleet.uavs)
    used = [{b + i for i in range(n)} | {b - 40 + i for i in range(n)} | {s + i for i in range(n)}
            for b, s in blocks]
    assert sum(len(u) for u in used) == len(set().union(*used)) == 4 * 3 * n
    real_time = DemoOptions("paper", sc, cfgs, Path("unused"), lockstep=False)
    assert demo_jobs(real_time) == 1


def test_demo_failing_configuration_exits_2_while_others_fly(tmp_path: Path) -> None:
    import socket

    base, swarm = free_port_blocks(3)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", swarm))  # the first configuration's daemon cannot bind
        res = subprocess.run(
            [sys.executable, "-m", "mavplan", "demo", "small", "--w", "1", "--w", "0.5",
             "--out", str(tmp_path / "out"), "--base-port", str(base), "--swarm-port",
             str(swarm)], capture_output=True, text=True, timeout=240)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "w=1: the replan daemon failed" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "report.json").exists()
