"""Mission client behaviours the mutation run (docs/testing.md) showed untested: the
exact reports of compare_plans and of a download given up, tolerances at their edges,
legacy float items in a local frame."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.link import LinkConfig
from mavlink_bridge.mission_client import (
    WAIT_SLICE_S,
    MissionTimeout,
    _item_from_msg,
    _plan_type,
    compare_plans,
)
from mission_planner.mission_items import MissionItem
from tests.mavlink_bridge.helpers import make_mission, sim_rig


def _with(item: MissionItem, **fields: object) -> MissionItem:
    return dataclasses.replace(item, **fields)  # type: ignore[arg-type]


def test_compare_plans_names_both_counts() -> None:
    a = make_mission(3)
    assert compare_plans(a, a[:2]) == ["3 items sent, 2 on the vehicle"]


def test_compare_plans_skips_only_the_home_item() -> None:
    a = make_mission(3)
    b = [_with(a[0], x=a[0].x + 50), _with(a[1], y=a[1].y + 7), a[2]]
    assert compare_plans(a, b, skip_home=True) == [
        f"item 1 y: sent {a[1].y}, vehicle has {a[1].y + 7}"]


def test_compare_plans_absolute_tolerance_is_a_thousandth() -> None:
    a = [_with(make_mission(1)[0], param1=0.0)]
    assert compare_plans(a, [_with(a[0], param1=0.0009)]) == []
    assert compare_plans(a, [_with(a[0], param1=0.0011)]) == [
        "item 0 param1: sent 0, vehicle has 0.0011"]


def test_compare_plans_relative_tolerance_is_a_millionth() -> None:
    a = [_with(make_mission(1)[0], z=1.0e6)]
    assert compare_plans(a, [_with(a[0], z=1.0e6 + 0.9)]) == []     # 9e-7 relative
    assert compare_plans(a, [_with(a[0], z=1.0e6 + 1.1)]) != []     # 1.1e-6 relative


def test_compare_plans_nan_differs_from_a_number() -> None:
    a = make_mission(1)
    assert math.isnan(a[0].param4)
    assert compare_plans(a, [_with(a[0], param4=0.0)]) == [
        "item 0 param4: sent nan, vehicle has 0"]
    assert compare_plans([_with(a[0], param4=0.0)], a) == [
        "item 0 param4: sent 0, vehicle has nan"]


def test_plan_type_refuses_mixed_types_naming_them() -> None:
    items = [make_mission(1)[0], make_mission(1, mission_type=1)[0]]
    with pytest.raises(ValueError, match=r"several mission types \[0, 1\]: upload them apart"):
        _plan_type(items, None)
    assert _plan_type(items, 2) == 2
    assert _plan_type([], None) == 0


def test_legacy_float_item_in_a_local_frame_is_scaled_by_ten_thousand() -> None:
    # MAV_FRAME_LOCAL_NED (1): x, y in metres; MISSION_ITEM_INT carries them * 1e4
    msg = mavlink.MAVLink_mission_item_message(245, 190, 2, 1, 16, 0, 1, 0.0, 0.0, 0.0,
                                               0.0, 12.3456, -7.5, 5.0, 0)
    it = _item_from_msg(msg, 0)
    assert (it.frame, it.x, it.y) == (1, 123456, -75000)


def test_a_download_the_vehicle_always_aborts_is_given_up_naming_the_count() -> None:
    r = sim_rig()
    r.client.upload(make_mission(4))
    tries = {"n": 0}

    def abort(msg, sender, mtype) -> None:  # as PX4 answers an unexpected seq
        tries["n"] += 1
        r.vehicle._ack(sender, mtype, 1)
        r.vehicle.state = "idle"

    r.vehicle._on_mission_request_int = abort  # type: ignore[method-assign]
    n = r.client.timing.max_retries + 1
    with pytest.raises(MissionTimeout, match=rf"^mission download: the vehicle aborted it "
                                             rf"{n} times$"):
        r.client.download()
    assert r.client.stats.download_restarts == n
    assert tries["n"] == n   # one abort per attempt, no attempt more


def test_upload_as_another_plan_type_stores_the_items_as_that_type() -> None:
    r = sim_rig()
    items = make_mission(4)   # mission items (type 0) uploaded as a fence (type 1)
    r.client.upload(items, mission_type=1)
    assert r.vehicle.plans[0] == []
    assert r.vehicle.plans[1] == [_with(it, mission_type=1) for it in items]
    assert [it.mission_type for it in r.client.download(1)] == [1] * 4


def _from(src_system: int, src_component: int, target_system: int | None) -> object:
    mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    msg = (mav.heartbeat_encode(2, 12, 0, 0, 0) if target_system is None
           else mav.mission_count_encode(target_system, 190, 3, 0))
    msg.pack(mav)   # fills in the header: source system and component
    return msg


def test_only_the_target_vehicle_s_messages_to_us_or_to_all_are_taken() -> None:
    client = sim_rig().client   # we are 245/190, the vehicle 1/1
    assert client._is_for_us(_from(1, 1, 245))
    assert client._is_for_us(_from(1, 1, 0))        # broadcast
    assert client._is_for_us(_from(1, 1, None))     # no target field
    assert not client._is_for_us(_from(1, 1, 7))    # to another ground station
    assert not client._is_for_us(_from(2, 1, 245))  # another vehicle
    assert not client._is_for_us(_from(1, 2, 245))  # another component of the vehicle


def test_holds_are_counted_with_their_time() -> None:
    client = sim_rig().client
    client._wait(0.05)
    client._wait(0.02)
    assert client.stats.holds == 2
    assert client.stats.hold_s == pytest.approx(0.07)


def test_a_transfer_waiting_for_the_vehicle_calls_while_waiting_every_slice() -> None:
    client = sim_rig().client
    calls: list[float] = []
    client.while_waiting = lambda: calls.append(client.conn.now())
    t0 = client.conn.now()
    client._wait(1.0)
    assert client.conn.now() - t0 == pytest.approx(1.0, abs=WAIT_SLICE_S)  # the same wait
    assert len(calls) >= round(1.0 / WAIT_SLICE_S)
    gaps = [b - a for a, b in zip([t0, *calls], calls, strict=False)]
    assert max(gaps) <= WAIT_SLICE_S * 1.01


def test_an_upload_over_a_lossy_link_keeps_calling_while_waiting() -> None:
    r = sim_rig(LinkConfig(loss=0.3, seed=5))
    calls = {"n": 0}

    def tick() -> None:
        calls["n"] += 1

    r.client.while_waiting = tick
    items = make_mission(12)
    r.client.upload(items)
    assert r.vehicle.plans[0] == items
    assert calls["n"] > 0
