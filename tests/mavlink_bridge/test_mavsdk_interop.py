"""Our mission client against MAVSDK 4.1's MissionRawServer, a vehicle side nobody here wrote
(run in a process of its own)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavlink_bridge.connection import open_connection
from mavlink_bridge.mission_client import MissionClient, compare_plans
from tests.conftest import free_udp_port
from tests.mavlink_bridge.helpers import MavsdkAutopilot, make_mission

pytestmark = pytest.mark.slow


def test_upload_download_set_current_with_mavsdk_server(tmp_path: Path) -> None:
    pytest.importorskip("mavsdk")
    items = make_mission(30)
    port = free_udp_port()
    autopilot = MavsdkAutopilot(port, tmp_path).start()
    conn = open_connection(f"udpin:127.0.0.1:{port}", 245, 190)
    try:
        hb = conn.wait_heartbeat(20.0)
        assert hb is not None
        client = MissionClient(conn, hb.get_srcSystem(), hb.get_srcComponent())
        client.upload(items)
        got = client.download()
        # MAVSDK's server never ACKs DO_SET_MISSION_CURRENT: this only returns
        # once the legacy fallback got MISSION_CURRENT(seq=2) back
        client.set_current(2)
    finally:
        conn.close()
        autopilot.stop()
    assert compare_plans(items, got) == []
    assert client.stats.resends >= 2  # the unanswered command tries
