"""Lockstep: simulated time held at every event until the vehicle's agent acknowledges it."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import pytest

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink as M
from mission_planner.mission_builder import build_mission
from mission_planner.scenario import Scenario
from sitl.fleet import Fleet, FleetOptions
from tests.sitl.helpers import Gcs

pytestmark = pytest.mark.timeout(60)

PATH = [(0, 2), (1, 2), (2, 3), (3, 3), (4, 3)]


def _steps(gcs: Gcs, timeout: float = 5.0) -> Any:
    m = gcs.wait("TUNNEL", timeout, lambda t: t.payload_type == ls.PAYLOAD_TYPE_LOCKSTEP)
    return None if m is None else ls.decode(bytes(m.payload)[:m.payload_length])


def _ack(gcs: Gcs, step: int, wake_s: float = math.inf) -> None:
    n, data = ls.tunnel_fields(ls.encode_ack(ls.Ack(step, wake_s)))
    gcs.send(M.MAVLink_tunnel_message(1, 1, ls.PAYLOAD_TYPE_LOCKSTEP, n, data))


def _poll(condition: Any, timeout: float = 20.0) -> bool:
    """True as soon as condition() holds; False after a generous deadline."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return bool(condition())


def test_lockstep_holds_time_and_reports_each_centre(small: Scenario, gcs: Gcs) -> None:
    sc = dataclasses.replace(small, fleet=dataclasses.replace(small.fleet,
                                                              uavs=small.fleet.uavs[:1]))
    f = Fleet(sc, FleetOptions(lockstep=True, local_ports=(0,), remote_ports=(gcs.port,),
                               telemetry_cap_hz=1.0, lockstep_resend_s=0.1))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    with f:
        s0 = _steps(gcs)
        assert isinstance(s0, ls.Step) and s0.step == 0 and s0.state == ls.STATE_GROUND
        assert gcs.upload(1, build_mission(sc, 1, PATH).items).type == 0
        assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == 0
        assert gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == 0
        again = _steps(gcs)
        assert again == s0  # re-sent while unacknowledged
        assert f.t == 0.0  # nothing moved before step 0 is acknowledged
        _ack(gcs, 0)
        seen: list[ls.Step] = []
        deadline = time.monotonic() + 45.0  # generous: the fleet waits for each ack
        while time.monotonic() < deadline:
            st = _steps(gcs)
            assert isinstance(st, ls.Step)
            if seen and st.step == seen[-1].step:
                continue
            seen.append(st)
            held = f.t
            assert held <= st.time_s + 2 * f.opts.dt + 1e-9
            if st.state == ls.STATE_AT_CENTRE:  # held exactly over the centre it reported
                pos = f.vehicles[0].nav.st
                size = sc.grid.cell_size_m
                assert math.hypot(pos.x - (st.cell[0] + 0.5) * size,
                                  pos.y - (st.cell[1] + 0.5) * size) < 0.05
            _ack(gcs, st.step)
            if st.state == ls.STATE_DONE:
                break
        assert seen and seen[-1].state == ls.STATE_DONE
        assert _poll(lambda: not f.lockstep.waiting)  # done and acknowledged: no longer waited for
        t_done = f.t
        assert _poll(lambda: f.t > t_done + 1.0)  # time runs free again
    centres = [s for s in seen if s.state in (ls.STATE_AT_CENTRE, ls.STATE_DONE)]
    assert [s.cell for s in centres] == PATH
    assert [s.total_reports for s in centres] == list(range(1, len(PATH) + 1))
    v = sc.fleet.uavs[0].speed_mps
    size = sc.grid.cell_size_m
    for a, b, sa, sb in zip(PATH, PATH[1:], centres, centres[1:], strict=False):
        d = math.hypot(b[0] - a[0], b[1] - a[1])
        assert sb.time_s - sa.time_s == pytest.approx(d * size / v, abs=1e-3)
    flying = [s for s in seen if s.state == ls.STATE_AT_CENTRE]
    for s, nxt in zip(flying, PATH[1:], strict=False):
        assert s.next_cell == nxt  # where it flies next


def test_ack_wake_time_gets_a_step_of_its_own(small: Scenario, gcs: Gcs) -> None:
    """An ACK naming a wake-up time (a swarm message due then): the next step comes at the
    first physics step at or after it, between two centres."""
    sc = dataclasses.replace(small, fleet=dataclasses.replace(small.fleet,
                                                              uavs=small.fleet.uavs[:1]))
    f = Fleet(sc, FleetOptions(lockstep=True, local_ports=(0,), remote_ports=(gcs.port,),
                               telemetry_cap_hz=1.0, lockstep_resend_s=0.1))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    with f:
        s0 = _steps(gcs)
        assert isinstance(s0, ls.Step)
        assert gcs.upload(1, build_mission(sc, 1, PATH).items).type == 0
        assert gcs.command(1, 400, 1.0).result == 0
        assert gcs.command(1, 176, 1, 4, 4).result == 0
        _ack(gcs, 0)
        first = None
        deadline = time.monotonic() + 30.0
        while first is None and time.monotonic() < deadline:  # the first centre reached
            st = _steps(gcs)
            if isinstance(st, ls.Step) and st.step > 0:
                if st.state == ls.STATE_AT_CENTRE:
                    first = st
                else:
                    _ack(gcs, st.step)
        assert first is not None
        wake = first.time_s + 1.0   # a centre is 40 m / 12 m/s = 3.3 s away
        _ack(gcs, first.step, wake)
        nxt = None
        while nxt is None and time.monotonic() < deadline:
            st = _steps(gcs)
            if isinstance(st, ls.Step) and st.step > first.step:
                nxt = st
    assert nxt is not None
    assert nxt.state == ls.STATE_FLYING
    assert wake <= nxt.time_s <= wake + f.opts.dt + 1e-9


def test_lockstep_cli_flag_prints_lockstep(tmp_path: Any) -> None:
    import subprocess
    import sys
    from pathlib import Path

    from tests.conftest import free_udp_block

    root = Path(__file__).resolve().parents[2]
    base = free_udp_block(3)
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "small", "--lockstep",
                             "--base-port", str(base), "--duration", "5"], cwd=root,
                            stdout=subprocess.PIPE, text=True,
                            env={"PYTHONPATH": str(root), "PATH": ""})
    assert proc.stdout is not None
    lines = [proc.stdout.readline() for _ in range(4)]
    assert "lockstep" in lines[3]
    proc.terminate()
    proc.wait(timeout=10)
    assert proc.returncode == 0


def test_time_runs_in_real_time_once_every_vehicle_is_out_of_the_loop() -> None:
    """Held while a step is unacknowledged, free up to the next event, then (everyone
    done and told) paced to the wall clock instead of as fast as the machine allows."""
    from types import SimpleNamespace

    from sitl.lockstep import FleetLockstep

    states = [ls.STATE_FLYING, ls.STATE_FLYING]
    vehicles = [SimpleNamespace(lockstep=SimpleNamespace(
        wake_s=math.inf, on_ack=None,
        state=lambda centre, k=k: (states[k], (0, 0), (-1, -1)))) for k in range(2)]
    fl = FleetLockstep(vehicles, resend_s=0.25)  # type: ignore[arg-type]
    for i, v in enumerate(vehicles):
        fl.attach(i, v)  # type: ignore[arg-type]
    fl.step, fl.waiting = 4, {0, 1}
    assert fl.target(now=10.0, t=3.0) == 3.0          # held for the acks
    vehicles[0].lockstep.on_ack(4)
    states[1] = ls.STATE_DONE
    vehicles[1].lockstep.on_ack(4)
    assert not fl.waiting and not fl.all_finished
    assert fl.target(now=10.0, t=3.0) == math.inf     # free up to the next event
    states[0] = ls.STATE_DONE
    fl.step, fl.waiting = 5, {0}
    vehicles[0].lockstep.on_ack(5)
    assert fl.all_finished
    assert fl.target(now=20.0, t=7.0) == 7.0
    assert fl.target(now=21.5, t=7.02) == pytest.approx(8.5)   # one second per second


def test_status_held_at_step_zero_is_the_status_of_that_instant(small: Scenario,
                                                                gcs: Gcs) -> None:
    """ArduPilot boots to readiness just before step 0 holds time, between two GPS_RAW_INT
    of its schedule: the agent is still told of the fix (and healthy sensors) while time is
    held, or it would wait for a fix that only a running clock could bring."""
    sc = dataclasses.replace(small, fleet=dataclasses.replace(small.fleet,
                                                              uavs=small.fleet.uavs[:1]))
    # ready at 5.01 s; the 5 Hz GPS_RAW_INT goes out at 5.0 s (no fix) and 5.2 s, and
    # step 0 holds time at 5.02 s
    f = Fleet(sc, FleetOptions(lockstep=True, local_ports=(0,), remote_ports=(gcs.port,),
                               autopilot=("ardupilot",), ready_after_s=5.01,
                               lockstep_resend_s=0.1))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    with f:
        s0 = _steps(gcs)
        assert isinstance(s0, ls.Step) and s0.step == 0
        fix = gcs.wait("GPS_RAW_INT", 3.0, lambda m: m.fix_type >= M.GPS_FIX_TYPE_3D_FIX)
        status = gcs.wait("SYS_STATUS", 3.0, lambda m: m.onboard_control_sensors_health
                          & M.MAV_SYS_STATUS_SENSOR_GPS)
        assert f.lockstep.step == 0 and f.lockstep.waiting  # still held
    assert fix is not None and status is not None
    assert f.t == pytest.approx(5.02)
