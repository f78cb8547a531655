"""Parametric control end to end: `mavplan sitl` and `mavplan replan --gcs` as processes, a
ground station (pymavlink, or MAVProxy as a process) on 127.0.0.1 setting the MP_*
parameters of the agents in flight (docs/parameters.md)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import mavlink_bridge  # noqa: F401  (MAVLink 2 before mavutil)
from mavplan.procs import free_port_blocks, stop_process
from mission_planner.plan_file import read_plan
from tests.mavplan.loop_helpers import Loop, wait_daemon

pytestmark = pytest.mark.slow

COMP = 191
REAL32, INT32 = 9, 6
N_PARAMS = 7


def _gcs(port: int) -> Any:
    from pymavlink import mavutil

    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245,
                                      source_component=190)


def _recv_until(gcs: Any, pred: Callable[[Any], bool], timeout: float,
                on: Callable[[Any], None] | None = None) -> Any | None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        if on is not None:
            on(m)
        if pred(m):
            return m
    return None


def _name(m: Any) -> str:
    pid = m.param_id
    return (pid.decode() if isinstance(pid, bytes) else str(pid)).rstrip("\0")


def _text(m: Any) -> str:
    t = m.text
    return (t.decode() if isinstance(t, bytes) else str(t)).rstrip("\0")


def _wait_flying(state: Path, uavs: list[int], lp: Loop, visits: int = 2) -> None:
    end = time.monotonic() + 120
    while time.monotonic() < end:
        logs = [state / f"uav{u}.jsonl" for u in uavs]
        if all(p.exists() and p.read_text().count('"r":"visit"') >= visits for p in logs):
            return
        time.sleep(0.05)
    pytest.fail("the vehicles did not fly\n" + lp.logs())


def _params_of(gcs: Any, sysid: int) -> dict[str, Any]:
    got: dict[str, Any] = {}
    gcs.mav.param_request_list_send(sysid, COMP)
    _recv_until(gcs, lambda m: len(got) == N_PARAMS, 10.0,
                on=lambda m: got.__setitem__(_name(m), m) if (
                    m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == sysid
                    and m.get_srcComponent() == COMP) else None)
    return got


def _value_from(gcs: Any, sysid: int, name: str, timeout: float = 5.0) -> Any | None:
    return _recv_until(gcs, lambda m: m.get_type() == "PARAM_VALUE" and _name(m) == name
                       and m.get_srcSystem() == sysid, timeout)


def test_pymavlink_gcs_turns_the_knob_for_the_fleet_in_flight(loop: Loop, tmp_path: Path):
    port = free_port_blocks(1)[0]
    gcs = _gcs(port)
    state, missions = tmp_path / "state", tmp_path / "missions"
    loop.start_sitl("--speedup", "3")
    d = loop.start_daemon("--exit-when-done", "--w", "1", "--gcs", f"udpout:127.0.0.1:{port}",
                          "--state", str(state), "--missions-dir", str(missions))
    try:
        beats: set[int] = set()
        _recv_until(gcs, lambda m: len(beats) == 3, 60.0, on=lambda m: beats.add(
            m.get_srcSystem()) if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == COMP
            and m.type == 18 else None)   # MAV_TYPE_ONBOARD_CONTROLLER
        assert beats == {1, 2, 3}, loop.logs()
        for sysid in (1, 2, 3):   # every agent lists its parameters
            params = _params_of(gcs, sysid)
            assert set(params) == {"MP_W", "MP_BOUND", "MP_CRIT", "MP_PSI", "MP_WSTEP",
                                   "MP_COST", "MP_SCOPE"}, loop.logs()
            assert {m.param_count for m in params.values()} == {N_PARAMS}
            assert sorted(m.param_index for m in params.values()) == list(range(N_PARAMS))
            assert params["MP_W"].param_value == 1.0 and params["MP_BOUND"].param_value == 0
        _wait_flying(state, [1, 2, 3], loop)

        # bad writes: nothing changes, the value in force comes back
        for name, value, ptype in (("MP_W", math.nan, REAL32), ("MP_W", 1.5, REAL32),
                                   ("MP_W", 0.0, INT32), ("MP_COST", 2.0, INT32)):
            gcs.mav.param_set_send(1, COMP, name.encode(), value, ptype)
            back = _value_from(gcs, 1, name)
            assert back is not None, (name, value)
            assert back.param_value == (1.0 if name == "MP_W" else 0.0), (name, value)
        gcs.mav.param_set_send(1, COMP, b"MP_NOPE", 0.5, REAL32)
        text = _recv_until(gcs, lambda m: m.get_type() == "STATUSTEXT"
                           and "unknown param" in _text(m), 5.0)
        assert text is not None and _text(text) == "UAV 1: unknown param: MP_NOPE"

        # MP_W = 0 on agent 1 with the default scope (fleet): every agent replans
        gcs.mav.param_set_send(1, COMP, b"MP_W", 0.0, REAL32)
        texts: dict[int, str] = {}
        values: dict[int, float] = {}

        def collect(m: Any) -> None:
            if m.get_srcComponent() != COMP:
                return
            if m.get_type() == "STATUSTEXT" and _text(m).startswith("UAV "):
                texts[m.get_srcSystem()] = _text(m)
            elif m.get_type() == "PARAM_VALUE" and _name(m) == "MP_W":
                values[m.get_srcSystem()] = m.param_value

        _recv_until(gcs, lambda m: len(texts) == 3 and len(values) == 3, 30.0, on=collect)
        assert values == {1: 0.0, 2: 0.0, 3: 0.0}, loop.logs()
        assert sorted(texts) == [1, 2, 3], (texts, loop.logs())
        for sysid, t in texts.items():
            assert t.startswith(f"UAV {sysid}: w 1 -> 0, path "), t
            assert "cells, danger" in t
        wait_daemon(d, 240, loop)
    finally:
        gcs.close()
    rep = loop.report()
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    for u in rep["uavs"]:
        (ch,) = u["changes"]
        assert ch["description"] == "w 1 -> 0" and ch["uploaded"], ch
        assert ch["source"] == ("gcs" if u["id"] == 1 else "fleet from agent 1")
        assert ch["path_after"] <= ch["path_before"] + 1e-9     # w 0: the shortest way
        # the mission uploaded for the change differs from the one flown before it
        k = ch["mission"]
        old = read_plan(missions / f"uav{u['id']}_{k - 1:03d}.plan")
        new = read_plan(missions / f"uav{u['id']}_{k:03d}.plan")
        assert [(i.x, i.y) for i in old.mission] != [(i.x, i.y) for i in new.mission]
    log = (tmp_path / "replan.log").read_text()
    assert "UAV 2: w 1 -> 0, path" in log
    t_set = rep["uavs"][0]["changes"][0]["t_wall"]   # agent 1 took the PARAM_SET
    print("PARAM_SET at agent 1 -> each agent's upload, s:", json.dumps(
        {u["id"]: round(u["changes"][0]["t_wall"] + u["changes"][0]["set_to_upload_s"]
                        - t_set, 4) for u in rep["uavs"]}))


def test_mavproxy_sets_a_parameter_of_one_agent(loop: Loop, tmp_path: Path):
    pytest.importorskip("MAVProxy", reason="MAVProxy is in the test extra")
    port = free_port_blocks(1)[0]
    state = tmp_path / "state"
    loop.start_sitl("--speedup", "3")
    d = loop.start_daemon("--exit-when-done", "--w", "1", "--gcs", f"udpout:127.0.0.1:{port}",
                          "--state", str(state))
    out = tmp_path / "mavproxy.log"
    mp = subprocess.Popen(
        [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}",
         "--target-system", "2", "--target-component", str(COMP), "--no-state",
         "--default-modules", "param"],
        stdout=out.open("w"), stderr=subprocess.STDOUT, stdin=subprocess.PIPE, text=True,
        cwd=tmp_path)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and f"Received {N_PARAMS} parameters" not in (
                out.read_text()):
            time.sleep(0.05)
        assert f"Received {N_PARAMS} parameters" in out.read_text(), out.read_text()
        _wait_flying(state, [2], loop)
        assert mp.stdin is not None
        mp.stdin.write("param set MP_SCOPE 0\n")
        mp.stdin.flush()
        log = tmp_path / "replan.log"
        end = time.monotonic() + 30
        while time.monotonic() < end and "UAV 2: MP_SCOPE 1 -> 0" not in log.read_text():
            time.sleep(0.05)
        assert "UAV 2: MP_SCOPE 1 -> 0" in log.read_text(), out.read_text()
        mp.stdin.write("param set MP_W 0\n")
        mp.stdin.flush()
        wait_daemon(d, 240, loop)
    finally:
        stop_process(mp, signal.SIGINT, 5.0)
    rep = loop.report()
    by = {u["id"]: u for u in rep["uavs"]}
    assert [c["description"] for c in by[2]["changes"]] == ["w 1 -> 0"], (
        out.read_text()[-2000:], loop.logs())
    assert by[1]["changes"] == [] and by[3]["changes"] == []   # MP_SCOPE 0: this UAV only


def test_fleet_change_survives_swarm_loss_and_a_restart_with_state(loop: Loop, tmp_path: Path):
    port = free_port_blocks(1)[0]
    gcs = _gcs(port)
    state = tmp_path / "state"
    gcs_url = f"udpout:127.0.0.1:{port}"
    loop.start_sitl("--speedup", "2")
    d1 = loop.start_daemon("--w", "1", "--gcs", gcs_url, "--state", str(state),
                           "--link-loss", "0.3", report="first.json", log_name="replan1.log")
    try:
        assert _recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT"
                           and m.get_srcSystem() == 2 and m.get_srcComponent() == COMP, 60.0)
        _wait_flying(state, [1, 2, 3], loop)
        gcs.mav.param_set_send(2, COMP, b"MP_W", 0.0, REAL32)
        texts: set[int] = set()
        _recv_until(gcs, lambda m: len(texts) == 3, 30.0, on=lambda m: texts.add(
            m.get_srcSystem()) if m.get_type() == "STATUSTEXT"
            and _text(m).startswith(f"UAV {m.get_srcSystem()}: w 1 -> 0") else None)
        assert texts == {1, 2, 3}, loop.logs()   # shared although 30 % of the swarm is lost
        stop_process(d1, signal.SIGKILL)
        d2 = loop.start_daemon("--w", "1", "--gcs", gcs_url, "--state", str(state),
                               "--exit-when-done", report="second.json",
                               log_name="replan2.log")
        for sysid in (1, 2, 3):   # the restarted agents fly what was in force
            got: list[Any] = []

            def ask(sysid: int = sysid) -> None:
                gcs.mav.param_request_read_send(sysid, COMP, b"MP_W", -1)

            end = time.monotonic() + 60
            while not got and time.monotonic() < end:
                ask()
                m = _value_from(gcs, sysid, "MP_W", 1.0)
                if m is not None:
                    got.append(m)
            assert got and got[0].param_value == 0.0, (sysid, loop.logs())
        wait_daemon(d2, 240, loop)
    finally:
        gcs.close()
    rep = loop.report("second.json")
    assert all(u["done"] and not u["lost"] for u in rep["uavs"]), loop.logs()
    assert all(u["replans"] for u in rep["uavs"]), loop.logs()   # at least the restart's
    assert all(r["w"] == 0.0 for u in rep["uavs"] for r in u["replans"]), loop.logs()
    assert "resumed planner settings" in (tmp_path / "replan2.log").read_text()
