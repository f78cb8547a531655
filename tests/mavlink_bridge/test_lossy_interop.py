"""Transfers through the lossy UDP proxy (20 % loss, 10 % dup, 10 % reorder each way)
against vehicle sides we did not write for the client: MAVSDK 4.1's mission_raw_server
and mavplan's SITL, each in a process of its own."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from mavlink_bridge.connection import open_connection
from mavlink_bridge.link import LinkConfig, LinkModel, UdpLinkProxy
from mavlink_bridge.mission_client import MissionClient, MissionError, compare_plans
from mission_planner.mission_items import MissionItem
from tests.conftest import free_udp_port
from tests.mavlink_bridge.helpers import MavsdkAutopilot, make_mission

pytestmark = pytest.mark.slow

BAD = {"loss": 0.2, "dup": 0.1, "reorder": 0.1, "latency_ms": 2.0}


def _reseed(proxy: UdpLinkProxy, seed: int) -> None:
    cfg = LinkConfig(seed=seed, **BAD)
    proxy.forward, proxy.backward = LinkModel(cfg, 0), LinkModel(cfg, 1)


def _fence() -> list[MissionItem]:
    return [MissionItem(i, 0, 5001, int(i == 0), 0, 4.0, 0, 0, 0, 473970000 + 3000 * (i % 2),
                        85450000 + 3000 * (i // 2), 0.0, 1) for i in range(4)]


def test_uploads_to_mavsdk_mission_server_through_a_bad_link(tmp_path: Path) -> None:
    pytest.importorskip("mavsdk")
    items = make_mission(6)
    seeds = range(8)
    listen, gport = free_udp_port(), free_udp_port()
    proxy = UdpLinkProxy(("127.0.0.1", listen), ("127.0.0.1", gport),
                         LinkConfig(seed=99)).start()
    autopilot = MavsdkAutopilot(listen, tmp_path).start()
    conn = open_connection(f"udpin:127.0.0.1:{gport}", 245, 190)
    results = []
    try:
        hb = conn.wait_heartbeat(20.0)
        assert hb is not None
        client = MissionClient(conn, hb.get_srcSystem(), hb.get_srcComponent())
        for seed in seeds:
            while True:
                if autopilot.dead():
                    autopilot.restart()
                    # MAVSDK's native server has crashed under this traffic: tolerate a
                    # rare crash, and name it, but not one that cannot live through the run
                    assert len(autopilot.crashes) <= 2, autopilot.crashes
                _reseed(proxy, seed)
                try:
                    client.upload(items)
                    got = client.download()
                except MissionError:
                    if not autopilot.dead():
                        raise
                    continue  # MAVSDK died under us: the same seed again, on a new one
                break
            results.append((seed, compare_plans(items, got)))
    finally:
        conn.close()
        autopilot.stop()
        proxy.stop()
    for crash in autopilot.crashes:
        warnings.warn(f"MAVSDK's mission server died and was restarted: {crash}", stacklevel=1)
    assert results == [(s, []) for s in seeds]


def test_upload_and_verify_against_the_sitl_through_a_bad_link() -> None:
    remote, base, gport = free_udp_port(), free_udp_port(), free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mavplan", "sitl", "small", "--base-port", str(base),
         "--remote-base-port", str(remote), "--duration", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    proxy = UdpLinkProxy(("127.0.0.1", remote), ("127.0.0.1", gport), LinkConfig()).start()
    conn = open_connection(f"udpin:127.0.0.1:{gport}", 245, 190)
    try:
        assert proc.stdout is not None and "vehicle 1" in proc.stdout.readline()
        assert conn.wait_heartbeat(20.0, system_id=1) is not None
        client = MissionClient(conn, 1, 1)
        mission, fence = make_mission(6), _fence()
        for seed in range(5):
            _reseed(proxy, seed)
            client.upload(mission)
            client.upload(fence)
            assert compare_plans(mission, client.download(0)) == [], seed
            assert compare_plans(fence, client.download(1)) == [], seed
        assert client.stats.resends > 0  # the link did lose packets
    finally:
        conn.close()
        proxy.stop()
        proc.terminate()
        proc.wait(10)
