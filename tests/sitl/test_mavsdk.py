"""Interoperability with a client nobody here wrote: MAVSDK 4.1 (MAVLINK.md section 8).

The vehicles run in their own process, started by the `mavplan_fleet` fixture (the pytest
plugin, docs/testing.md); MAVSDK listens with udpin:// on the port the vehicle sends to,
discovers it as PX4, uploads a mission with mission_raw, downloads it identical, arms,
starts it and follows it to completion.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

import psutil
import pytest

from mission_planner.mission_builder import build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import Scenario
from sitl.testing import SitlFleet

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]


@pytest.fixture(params=["ideal", "quad"])
def sitl(mavplan_fleet: Callable[..., SitlFleet], request: pytest.FixtureRequest) -> SitlFleet:
    return mavplan_fleet("small", speedup=20.0, telemetry_cap_hz=10.0, model=request.param)


def _to_mavsdk(items: list[MissionItem]) -> list[object]:
    from mavsdk.asyncio.plugins.mission_raw import MissionItem as MsdkItem

    return [MsdkItem(seq=it.seq, frame=it.frame, command=it.command, current=it.current,
                     autocontinue=it.autocontinue, param1=it.param1, param2=it.param2,
                     param3=it.param3, param4=it.param4, x=it.x, y=it.y, z=it.z,
                     mission_type=it.mission_type) for it in items]


def _same(a: object, b: MissionItem) -> bool:
    fields = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2",
              "param3", "param4", "x", "y", "z", "mission_type")
    for f in fields:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(y, float) and math.isnan(y):
            if not math.isnan(x):
                return False
        elif x != y:
            return False
    return True


async def _mavsdk_session(url: str, items: list[MissionItem]) -> dict[str, object]:
    from mavsdk import ComponentType
    from mavsdk.asyncio import Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    out: dict[str, object] = {}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as gcs:
        await gcs.add_any_connection(url)
        system = await gcs.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK did not discover the vehicle"
        out["autopilot"] = int(await system.autopilot_type())
        out["sysid"] = await system.get_system_id()
        mission = MissionRawAsync(system)
        await mission.upload_mission(_to_mavsdk(items))
        out["download"] = await mission.download_mission()
        action = ActionAsync(system)
        await action.set_takeoff_altitude(12.5)  # the parameter protocol (MIS_TAKEOFF_ALT)
        out["takeoff_alt"] = await action.get_takeoff_altitude()
        await action.arm()
        await mission.start_mission()
        end = time.monotonic() + 60.0
        progress = []
        while time.monotonic() < end:
            p = await mission.mission_progress()
            progress.append((p.current, p.total))
            if await mission.is_mission_finished():
                out["finished"] = True
                break
            await asyncio.sleep(0.05)
        p = await mission.mission_progress()  # the last word, however late we polled
        progress.append((p.current, p.total))
        out["progress"] = progress
    return out


def test_mavsdk_discovers_uploads_downloads_and_flies(sitl: SitlFleet, small: Scenario) -> None:
    items = build_mission(small, 1, [(0, 2), (1, 2), (2, 3), (3, 3), (4, 3)]).items
    res = asyncio.run(_mavsdk_session(sitl.url(1, style="mavsdk"), items))
    assert res["autopilot"] == 1  # Autopilot.PX4
    assert res["sysid"] == 1
    assert res["takeoff_alt"] == pytest.approx(12.5)
    down = res["download"]
    assert isinstance(down, list) and len(down) == len(items)
    assert all(_same(a, b) for a, b in zip(down, items, strict=True))
    assert res.get("finished") is True
    progress = res["progress"]
    assert isinstance(progress, list)
    currents = [c for c, _ in progress]
    assert currents == sorted(currents) and max(currents) >= len(items) - 1
    assert {t for _, t in progress} == {len(items)}
    held = sitl.mission(1)  # what the simulator holds is what MAVSDK sent
    assert len(held) == len(items) and all(_same(a, b) for a, b in zip(held, items, strict=True))
    assert sitl.state(1).complete
    assert psutil.Process(sitl.pid).is_running()  # the vehicle process is still serving
