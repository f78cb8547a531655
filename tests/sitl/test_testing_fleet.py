"""The fleet object the plugin's fixtures return, used from this suite's own tests."""

from __future__ import annotations

import os
from collections.abc import Callable

import psutil
import pytest
from pymavlink import mavutil

from mavlink_bridge.dialect import mavlink as M
from sitl.testing import SitlFleet

pytestmark = pytest.mark.timeout(120)

Factory = Callable[..., SitlFleet]


def _heartbeat(fleet: SitlFleet, uav: int | None = None) -> object:
    m = mavutil.mavlink_connection(fleet.url(uav), source_system=245)
    try:
        return m.recv_match(type="HEARTBEAT", blocking=True, timeout=15)
    finally:
        m.close()


def test_two_fleets_in_one_test_use_different_ports(mavplan_fleet: Factory) -> None:
    a = mavplan_fleet("small")
    b = mavplan_fleet("small", autopilot="ardupilot")
    assert not set(a.ports + a.local_ports) & set(b.ports + b.local_ports)
    assert a.pid != b.pid and os.getpid() not in (a.pid, b.pid)
    hb_a, hb_b = _heartbeat(a, 3), _heartbeat(b, 3)
    assert hb_a is not None and hb_a.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb_b is not None and hb_b.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA


def test_vehicle_fixture_is_at_home_disarmed(mavplan_vehicle: Factory) -> None:
    v = mavplan_vehicle(home=(46.5, 7.25), altitude=30.0, speed=6.0)
    s = v.state()
    assert (s.lat, s.lon) == pytest.approx((46.5, 7.25), abs=1e-6)
    assert (s.armed, s.mode, s.total, s.arrived, s.on_ground) == (
        False, "AUTO.LOITER", 0, False, True)
    assert v.url() == v.url(1)
    assert v.url(style="mavsdk") == f"udpin://127.0.0.1:{v.ports[0]}"
    assert _heartbeat(v) is not None


def test_url_and_uav_id_errors_name_them(mavplan_fleet: Factory) -> None:
    f = mavplan_fleet("small")
    with pytest.raises(ValueError, match="style 'qgc'"):
        f.url(1, style="qgc")
    with pytest.raises(ValueError, match="uav_id 9"):
        f.state(9)
    with pytest.raises(ValueError, match="uav_id: this fleet has 3 vehicles"):
        f.url()


def test_wait_until_timeout_says_what_each_vehicle_was_doing(mavplan_fleet: Factory) -> None:
    f = mavplan_fleet("small", speedup=50.0)
    with pytest.raises(TimeoutError) as exc:
        f.wait_until(lambda fl: fl.state(1).arrived, timeout_s=2.0)
    msg = str(exc.value)
    assert "simulated" in msg
    assert "uav 1 (px4): disarmed, AUTO.LOITER, no mission" in msg
    assert "uav 3 (px4)" in msg
    assert f.sim_time() >= 2.0


def test_kill_silences_a_vehicle_and_restart_brings_it_back(mavplan_fleet: Factory) -> None:
    f = mavplan_fleet("small", speedup=20.0)
    assert _heartbeat(f, 2) is not None
    f.kill(2)
    assert f.state(2).running is False
    m = mavutil.mavlink_connection(f.url(2))
    try:
        # drain what was in flight, then nothing more comes
        while m.recv_match(blocking=True, timeout=0.5) is not None:
            pass
        assert m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0) is None
        f.restart(2)
        assert f.state(2).running is True
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=15)
        assert hb is not None and hb.get_srcSystem() == 2
    finally:
        m.close()
    assert psutil.Process(f.pid).is_running()


def test_link_stats_count_what_the_fake_link_did(mavplan_fleet: Factory) -> None:
    f = mavplan_fleet("small", speedup=20.0,
                      link={"loss": 0.3, "dup": 0.3, "latency_ms": 5, "seed": 3})
    assert _heartbeat(f, 1) is not None
    f.wait_until(lambda fl: fl.link_stats(1).from_vehicle.sent > 100, timeout_s=60)
    st = f.link_stats(1)
    assert st.impaired
    assert st.from_vehicle.dropped > 0 and st.from_vehicle.duplicated > 0
    assert st.delayed == st.from_vehicle.delivered + st.to_vehicle.delivered
    assert f.link_stats(2).to_vehicle.sent == 0  # nobody talked to vehicle 2
    clean = mavplan_fleet("small")
    assert clean.link_stats(1).impaired is False and clean.link_stats(1).dropped == 0


def test_close_stops_the_process_by_pid_and_frees_ports(mavplan_fleet: Factory) -> None:
    f = mavplan_fleet("small")
    pid, ports = f.pid, f.ports + f.local_ports
    f.close()
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    bound = {c.laddr.port for c in psutil.net_connections(kind="udp") if c.laddr}
    assert not set(ports) & bound
    with pytest.raises(RuntimeError, match="stopped"):
        f.state(1)


def test_restart_keeps_the_stored_mission_and_boots_disarmed(mavplan_fleet: Factory) -> None:
    from mission_planner.mission_builder import build_mission
    from tests.sitl.helpers import Gcs

    f = mavplan_fleet("small", speedup=20.0)
    items = build_mission(f.scenario, 1, [(0, 2), (1, 2), (2, 2)]).items
    gcs = Gcs()
    try:
        gcs.rebind(f.ports[0])
        gcs.peer = ("127.0.0.1", f.local_ports[0])
        assert gcs.upload(1, items).type == M.MAV_MISSION_ACCEPTED
        assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        f.wait_until(lambda fl: fl.state(1).armed, timeout_s=10)
        f.kill(1)
        f.restart(1)
    finally:
        gcs.close()
    s = f.state(1)
    assert f.mission(1) == items
    assert (s.running, s.armed, s.on_ground, s.total) == (True, False, True, len(items))
