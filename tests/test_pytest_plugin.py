"""The `mavplan` pytest plugin as a user meets it: a temporary project with no conftest,
run with pytest in a subprocess (pytester), that only has mavplan installed."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

# What a user writes: plain pymavlink upload through a lossy link, MAVSDK to fly.
USER_COMMON = '''
import asyncio
import time

from pymavlink import mavutil

from mission_planner.mission_items import MissionItem

TAKEOFF, WAYPOINT = 22, 16
FRAME = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def mission(lat, lon, first_seq=0):
    items = [MissionItem(seq=first_seq, frame=FRAME, command=TAKEOFF, current=0,
                         autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                         x=round(lat * 1e7), y=round(lon * 1e7), z=15.0)]
    for k in range(1, 4):
        items.append(MissionItem(seq=first_seq + k, frame=FRAME, command=WAYPOINT,
                                 current=0, autocontinue=1, param1=0.0, param2=0.0,
                                 param3=0.0, param4=0.0, x=round((lat + 3e-4 * k) * 1e7),
                                 y=round((lon + 2e-4 * k) * 1e7), z=15.0))
    return items


def upload(url, items, timeout=60.0):
    """Plain pymavlink mission upload, re-sending what the lossy link ate."""
    m = mavutil.mavlink_connection(url, source_system=245, source_component=190)
    try:
        assert m.wait_heartbeat(timeout=10) is not None
        end = time.monotonic() + timeout
        requested = False
        m.mav.mission_count_send(1, 1, len(items), 0)
        while time.monotonic() < end:
            msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                               blocking=True, timeout=0.5)
            if msg is None:  # count, request or final ACK lost: start again
                requested = False
                m.mav.mission_count_send(1, 1, len(items), 0)
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == 0 and requested:
                    return
                requested = False
                m.mav.mission_count_send(1, 1, len(items), 0)
                continue
            requested = True
            it = items[msg.seq]
            m.mav.mission_item_int_send(1, 1, it.seq, it.frame, it.command, it.current,
                                        it.autocontinue, it.param1, it.param2, it.param3,
                                        it.param4, it.x, it.y, it.z, it.mission_type)
        raise AssertionError("upload did not finish")
    finally:
        m.close()


async def fly_with_mavsdk(url, sitl_ready=None):
    from mavsdk import ComponentType
    from mavsdk.asyncio import Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as gcs:
        await gcs.add_any_connection(url)
        system = await gcs.first_autopilot(timeout_s=20.0)
        assert system is not None
        kind = int(await system.autopilot_type())
        action = ActionAsync(system)
        for attempt in range(20):  # commands can be lost on the lossy link
            try:
                await action.arm()
                break
            except Exception:
                await asyncio.sleep(0.2)
        mission = MissionRawAsync(system)
        for attempt in range(20):
            try:
                await mission.start_mission()
                break
            except Exception:
                await asyncio.sleep(0.2)
        return kind
'''

USER_PX4 = USER_COMMON + '''

def test_upload_through_lossy_link_then_fly(mavplan_fleet):
    fleet = mavplan_fleet("small", autopilot="px4", speedup=10.0, link={"loss": 0.2})
    home = fleet.state(1)
    items = mission(home.lat, home.lon)
    upload(fleet.url(1), items)
    assert fleet.mission(1) == items
    assert fleet.link_stats(1).dropped > 0
    kind = asyncio.run(fly_with_mavsdk(fleet.url(1, style="mavsdk")))
    assert kind == 1  # MAVSDK saw PX4
    fleet.wait_until(lambda f: f.state(1).arrived, timeout_s=300)
    s = fleet.state(1)
    assert s.armed and s.current == len(items) - 1
'''

USER_ARDUPILOT = USER_COMMON + '''
from mission_planner.autopilot_storage import stored_plan


def test_ardupilot_stores_its_own_form_and_flies(mavplan_fleet):
    # ArduCopter disarms 10 s after arming on the ground: leave MAVSDK the wall time to
    # start the mission once armed, even on a loaded machine
    fleet = mavplan_fleet("small", autopilot="ardupilot", speedup=4.0, link={"loss": 0.2})
    home = fleet.state(1)
    assert home.mode == "STABILIZE"
    fleet.wait_until(lambda f: f.state(1).t > 6.0, timeout_s=30)  # pre-arm checks pass
    # ArduPilot missions start with the home slot at seq 0
    items = [mission(home.lat, home.lon)[1]] + mission(home.lat, home.lon, first_seq=1)
    items[0] = items[0].__class__(**{**items[0].__dict__, "seq": 0, "command": WAYPOINT})
    upload(fleet.url(1), items)
    held = fleet.mission(1)
    assert held == stored_plan(items, "ardupilot", (home.lat, home.lon, 0.0))
    assert held != items  # seq 0 became the vehicle's home
    kind = asyncio.run(fly_with_mavsdk(fleet.url(1, style="mavsdk")))
    assert kind == 2  # MAVSDK saw ArduPilot
    fleet.wait_until(lambda f: f.state(1).arrived, timeout_s=300)
    assert fleet.state(1).mode == "AUTO"
'''

USER_FAILS = '''
import json
import multiprocessing.forkserver
import os
from pathlib import Path


def test_fails_with_a_fleet_running(mavplan_fleet, mavplan_vehicle):
    f = mavplan_fleet("small", link={"loss": 0.1, "latency_ms": 5})
    v = mavplan_vehicle(home=(47.4, 8.5))
    info = {"pids": [f.pid, v.pid, os.getpid(),
                     multiprocessing.forkserver._forkserver._forkserver_pid],
            "ports": f.ports + f.local_ports + v.ports + v.local_ports}
    Path("info.json").write_text(json.dumps(info))
    assert f.state(2).uav_id == 2
    raise AssertionError("this test fails on purpose")
'''

USER_XDIST = '''
import json
import os
import time
from pathlib import Path

import pytest
from pymavlink import mavutil


@pytest.mark.parametrize("k", range(4))
def test_fleet_on_its_own_ports(mavplan_fleet, k):
    t0 = time.time()
    f = mavplan_fleet("small")
    worker = os.environ.get("PYTEST_XDIST_WORKER", "none")
    Path(f"started-{worker}-{k}").write_text("")
    end = time.monotonic() + 60
    while not any(p.name.split("-")[1] != worker for p in Path().glob("started-*")):
        assert time.monotonic() < end, "the other worker never started a fleet"
        time.sleep(0.05)  # poll: wait until the other worker has a fleet up too
    for uav in f.uav_ids:
        m = mavutil.mavlink_connection(f.url(uav))
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        m.close()
        assert hb is not None and hb.get_srcSystem() == f.sysid(uav)
    Path(f"ports-{worker}-{k}.json").write_text(json.dumps(
        {"ports": f.ports + f.local_ports, "alive": [t0, time.time()]}))
'''


def _bound_udp_ports() -> set[int]:
    return {c.laddr.port for c in psutil.net_connections(kind="udp") if c.laddr}


def _gone(pid: int, timeout: float = 20.0) -> bool:
    """The process has exited (the forkserver leaves when its parent has: poll for it)."""
    end = time.monotonic() + timeout
    while True:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        if time.monotonic() > end:
            return False
        time.sleep(0.05)


def test_user_test_uploads_through_lossy_link_and_flies_px4(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_user=USER_PX4)
    res = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    res.assert_outcomes(passed=1)


def test_user_test_with_ardupilot_sees_its_stored_form(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_user=USER_ARDUPILOT)
    res = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    res.assert_outcomes(passed=1)


def test_failing_test_leaves_no_process_and_no_port(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_user=USER_FAILS)
    res = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    res.assert_outcomes(failed=1)
    info = json.loads(Path(pytester.path, "info.json").read_text())
    fleets, pytest_pid, forkserver = info["pids"][:2], info["pids"][2], info["pids"][3]
    assert all(_gone(pid, 0.0) for pid in fleets)  # stopped at teardown, before exit
    assert _gone(pytest_pid) and _gone(forkserver)
    ports = set(info["ports"])
    assert len(ports) == len(info["ports"])  # two fleets, no port shared
    assert not ports & _bound_udp_ports()
    for p in ports:  # and each can be bound again
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", p))
        s.close()


def test_parallel_workers_never_share_a_port(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_user=USER_XDIST)
    res = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", "-n", "2")
    res.assert_outcomes(passed=4)
    files = sorted(pytester.path.glob("ports-*.json"))
    runs = [json.loads(p.read_text()) for p in files]
    assert len(runs) == 4 and len({p.name.split("-")[1] for p in files}) == 2
    overlapping = 0
    for i, a in enumerate(runs):
        assert len(set(a["ports"])) == 6
        for b in runs[i + 1:]:
            if a["alive"][0] < b["alive"][1] and b["alive"][0] < a["alive"][1]:
                overlapping += 1  # alive at the same time: no port in common
                assert not set(a["ports"]) & set(b["ports"])
    assert overlapping >= 1  # the two workers did run fleets at the same time


def test_loading_the_plugin_imports_nothing_heavy_and_fixtures_no_numba() -> None:
    code = ("import sys; import sitl.testing.plugin; "
            "a = sorted(m for m in ('numpy', 'pyproj', 'mission_planner', 'sitl.fleet') "
            "if m in sys.modules); "
            "import sitl.testing.launch, sitl.testing.preload; "
            "print(a, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.strip()
    assert out == "[] False"
