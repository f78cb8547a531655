"""Our mission client against MAVSDK 4.1's MissionRawServer (a vehicle side nobody here wrote)."""

from __future__ import annotations

import asyncio

import pytest

from mavlink_bridge.connection import open_connection
from mavlink_bridge.mission_client import MissionClient, compare_plans
from tests.conftest import free_udp_port
from tests.mavlink_bridge.helpers import make_mission

pytestmark = pytest.mark.slow


def test_upload_download_set_current_with_mavsdk_server() -> None:
    pytest.importorskip("mavsdk.asyncio")
    from mavsdk import ComponentType
    from mavsdk.asyncio import Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync

    items = make_mission(30)

    async def scenario() -> tuple[list, int]:
        port = free_udp_port()
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        async with Mavsdk(cfg) as veh:
            await veh.add_any_connection(f"udpout://127.0.0.1:{port}")
            server = MissionRawServerAsync(await veh.server_component())  # keep it alive
            conn = open_connection(f"udpin:127.0.0.1:{port}", 245, 190)
            try:
                hb = await asyncio.to_thread(conn.wait_heartbeat, 10.0)
                assert hb is not None
                client = MissionClient(conn, hb.get_srcSystem(), hb.get_srcComponent())
                await asyncio.to_thread(client.upload, items)
                got = await asyncio.to_thread(client.download)
                # MAVSDK's server never ACKs DO_SET_MISSION_CURRENT: this only returns
                # once the legacy fallback got MISSION_CURRENT(seq=2) back
                await asyncio.to_thread(client.set_current, 2)
            finally:
                conn.close()
            del server
            return got, client.stats.resends

    got, resends = asyncio.run(asyncio.wait_for(scenario(), 60))
    assert compare_plans(items, got) == []
    assert resends >= 2  # the unanswered command tries
