"""The vehicle side of the mission protocol, driven with a fake clock (MAVLINK.md 1.3-1.5)."""

from __future__ import annotations

import math
from typing import Any

import pytest

from mavlink_bridge.dialect import mavlink as M
from mission_planner.mission_builder import build_mission
from mission_planner.mission_items import MissionItem
from sitl.mission_server import (
    ACCEPTED,
    ERROR,
    FENCE,
    MISSION,
    NO_SPACE,
    RALLY,
    UNSUPPORTED,
    UNSUPPORTED_FRAME,
    MissionServer,
    Plan,
)
from sitl.wire import plan_crc32
from tests.sitl.helpers import from_gcs, item_msg

GCS = (245, 190)
OTHER = (250, 1)


class Harness:
    def __init__(self, adaptive_retry: bool = True) -> None:
        self.out: list[Any] = []
        self.plans: list[tuple[Plan, int]] = []
        self.current = 0
        self.texts: list[str] = []
        self.srv = MissionServer(1, 1, self.out.append, on_plan=self._plan,
                                 get_current=lambda: self.current,
                                 on_set_current=self._set_current,
                                 statustext=lambda t, s: self.texts.append(t),
                                 adaptive_retry=adaptive_retry)
        self.now = 100.0

    def _plan(self, plan: Plan, current: int) -> None:
        self.plans.append((plan, current))
        self.current = current

    def _set_current(self, seq: int) -> bool:
        self.current = seq
        return True

    def rx(self, msg: Any, src: tuple[int, int] = GCS) -> list[Any]:
        self.out.clear()
        self.srv.handle(from_gcs(msg, src), self.now)
        return list(self.out)

    def tick(self, dt: float) -> list[Any]:
        self.out.clear()
        self.now += dt
        self.srv.tick(self.now)
        return list(self.out)

    def upload(self, items: list[MissionItem], mtype: int = MISSION,
               src: tuple[int, int] = GCS) -> Any:
        out = self.rx(M.MAVLink_mission_count_message(1, 1, len(items), mtype, 0), src)
        for it in items:
            assert out and out[-1].get_type() == "MISSION_REQUEST_INT", out
            assert out[-1].seq == it.seq
            out = self.rx(item_msg(it), src)
        assert len(out) == 1 and out[0].get_type() == "MISSION_ACK"
        return out[0]


@pytest.fixture
def h() -> Harness:
    return Harness()


@pytest.fixture
def mission(small: Any) -> list[MissionItem]:
    return build_mission(small, 1, [(0, 2), (1, 2), (2, 3), (3, 3)]).items


def test_upload_acks_once_with_px4_crc_as_opaque_id(h: Harness, mission: list[MissionItem]) -> None:
    ack = h.upload(mission)
    assert ack.type == ACCEPTED
    assert ack.opaque_id == plan_crc32(mission) != 0
    assert h.srv.plans[MISSION].items == tuple(mission)
    assert len(h.plans) == 1


def test_wrong_target_is_ignored(h: Harness) -> None:
    assert h.rx(M.MAVLink_mission_count_message(2, 1, 3, 0, 0)) == []
    assert h.rx(M.MAVLink_mission_count_message(1, 7, 3, 0, 0)) == []
    assert h.srv.stats.wrong_target == 2
    # component 190 (mission planner) and 0 (all) are accepted, as PX4
    out = h.rx(M.MAVLink_mission_count_message(1, 190, 3, 0, 0))
    assert out[0].get_type() == "MISSION_REQUEST_INT"


def test_other_partner_during_upload_gets_error_and_transfer_goes_on(
        h: Harness, mission: list[MissionItem]) -> None:
    h.rx(M.MAVLink_mission_count_message(1, 1, len(mission), 0, 0))
    h.rx(item_msg(mission[0]))
    out = h.rx(M.MAVLink_mission_count_message(1, 1, 2, 0, 0), OTHER)
    assert [(m.get_type(), m.type, m.target_system) for m in out] == [("MISSION_ACK", ERROR, 250)]
    out = h.rx(M.MAVLink_mission_count_message(1, 1, 2, 0, 0))  # same partner after item 0
    assert out[-1].type == ERROR and "Busy" in h.texts[-1]
    for it in mission[1:]:
        out = h.rx(item_msg(it))
    assert out[-1].get_type() == "MISSION_ACK" and out[-1].type == ACCEPTED


def test_repeated_count_before_item0_rerequests_item0(h: Harness) -> None:
    h.rx(M.MAVLink_mission_count_message(1, 1, 4, 0, 0))
    out = h.rx(M.MAVLink_mission_count_message(1, 1, 4, 0, 0))
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_REQUEST_INT", 0)]


def test_rerequest_every_250ms_and_abort_after_5s(mission: list[MissionItem]) -> None:
    h = Harness(adaptive_retry=False)  # PX4's fixed timer
    h.rx(M.MAVLink_mission_count_message(1, 1, len(mission), 0, 0))
    h.rx(item_msg(mission[0]))
    assert h.tick(0.1) == []
    out = h.tick(0.16)
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_REQUEST_INT", 1)]
    for _ in range(15):  # no cap on retries, as PX4
        out = h.tick(0.25)
        assert out[-1].get_type() == "MISSION_REQUEST_INT" and out[-1].seq == 1
    assert h.srv.busy
    h.tick(5.0 - 0.26 - 15 * 0.25 + 0.1)
    assert not h.srv.busy and "Operation timeout" in h.texts
    assert h.srv.plans[MISSION].count == 0  # nothing half-written
    assert h.rx(item_msg(mission[1])) == []


def test_adaptive_rerequest_follows_the_round_trip_and_never_waits_past_250ms(
        mission: list[MissionItem]) -> None:
    h = Harness()
    out = h.rx(M.MAVLink_mission_count_message(1, 1, len(mission), 0, 0))
    for it in mission[:3]:  # every item answered 10 ms after its request
        h.tick(0.01)
        out = h.rx(item_msg(it))
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_REQUEST_INT", 3)]
    rto = h.srv.retry_period
    assert 0.01 < rto < 0.25
    assert h.tick(rto * 0.9) == []
    out = h.tick(rto * 0.2)
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_REQUEST_INT", 3)]
    for _ in range(12):  # the vehicle keeps asking; backed off, at most PX4's 250 ms apart
        h.tick(0.25)
    assert h.srv.retry_period == 0.25
    assert h.srv.busy


def test_out_of_order_item_is_dropped(h: Harness, mission: list[MissionItem]) -> None:
    h.rx(M.MAVLink_mission_count_message(1, 1, len(mission), 0, 0))
    assert h.rx(item_msg(mission[1])) == []
    assert h.srv.stats.out_of_order_items == 1
    out = h.rx(item_msg(mission[0]))
    assert out[-1].seq == 1


def test_duplicate_last_item_is_reacked_with_same_id(h: Harness,
                                                     mission: list[MissionItem]) -> None:
    ack = h.upload(mission)
    out = h.rx(item_msg(mission[-1]))
    assert [(m.get_type(), m.type, m.opaque_id) for m in out] == [
        ("MISSION_ACK", ACCEPTED, ack.opaque_id)]
    assert len(h.plans) == 1


def test_identical_reupload_keeps_current_item(h: Harness, mission: list[MissionItem]) -> None:
    h.upload(mission)
    h.current = 3
    ack = h.upload(mission)
    assert ack.type == ACCEPTED and h.current == 3 and len(h.plans) == 1
    changed = [mission[0]] + [MissionItem(**{**it.__dict__, "z": it.z + 1.0})
                              for it in mission[1:]]
    h.upload(changed)
    assert len(h.plans) == 2 and h.current == 0


@pytest.mark.parametrize(("frame", "command", "result"), [
    (10, 16, UNSUPPORTED_FRAME),   # terrain frame
    (1, 16, UNSUPPORTED_FRAME),    # local NED
    (3, 178, UNSUPPORTED),         # DO_CHANGE_SPEED outside frame 2
    (2, 16, UNSUPPORTED),          # a waypoint without a position frame
    (3, 18, UNSUPPORTED),          # NAV_LOITER_TURNS: not in PX4's lists
    (3, 5002, ERROR),              # a fence vertex in a mission plan
])
def test_frame_and_command_acceptance_as_px4(h: Harness, mission: list[MissionItem],
                                              frame: int, command: int, result: int) -> None:
    bad = MissionItem(**{**mission[1].__dict__, "frame": frame, "command": command,
                         "param1": 4.0})
    h.rx(M.MAVLink_mission_count_message(1, 1, 2, 0, 0))
    h.rx(item_msg(mission[0]))
    out = h.rx(item_msg(bad))
    assert [(m.get_type(), m.type) for m in out] == [("MISSION_ACK", result)]
    assert not h.srv.busy and h.srv.plans[MISSION].count == 0


def test_count_over_capacity_is_no_space(h: Harness) -> None:
    out = h.rx(M.MAVLink_mission_count_message(1, 1, 5000, 0, 0))
    assert out[0].type == NO_SPACE


def test_download_returns_items_and_answers_legacy_request_with_int(
        h: Harness, mission: list[MissionItem]) -> None:
    ack = h.upload(mission)
    out = h.rx(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert out[0].get_type() == "MISSION_COUNT" and out[0].count == len(mission)
    assert out[0].opaque_id == ack.opaque_id
    got = []
    for seq in range(len(mission)):
        req = (M.MAVLink_mission_request_message if seq % 2 else
               M.MAVLink_mission_request_int_message)(1, 1, seq, 0)
        out = h.rx(req)
        assert out[0].get_type() == "MISSION_ITEM_INT"
        got.append(out[0])
    out = h.rx(M.MAVLink_mission_request_int_message(1, 1, len(mission) - 1, 0))  # re-send
    assert out[0].seq == len(mission) - 1
    h.rx(M.MAVLink_mission_ack_message(1, 1, 0, 0, 0))
    assert not h.srv.busy
    for m, it in zip(got, mission, strict=True):
        assert (m.x, m.y, m.command, m.frame) == (it.x, it.y, it.command, it.frame)
        assert math.isnan(m.param4) == math.isnan(it.param4)


def test_download_of_wrong_seq_aborts_with_error(h: Harness, mission: list[MissionItem]) -> None:
    h.upload(mission)
    h.rx(M.MAVLink_mission_request_list_message(1, 1, 0))
    out = h.rx(M.MAVLink_mission_request_int_message(1, 1, 3, 0))
    assert out[0].get_type() == "MISSION_ACK" and out[0].type == ERROR and not h.srv.busy


def test_mission_fence_and_rally_are_kept_apart(h: Harness, mission: list[MissionItem]) -> None:
    h.upload(mission)
    fence = [MissionItem(seq=k, frame=0, command=5002, current=0, autocontinue=0, param1=3.0,
                         param2=0.0, param3=0.0, param4=0.0, x=473980000 + k * 1000,
                         y=85460000 + (k % 2) * 1000, z=0.0, mission_type=FENCE)
             for k in range(3)]
    rally = [MissionItem(seq=0, frame=3, command=5100, current=0, autocontinue=0, param1=0.0,
                         param2=0.0, param3=0.0, param4=0.0, x=473981000, y=85461000, z=30.0,
                         mission_type=RALLY)]
    assert h.upload(fence, FENCE).type == ACCEPTED
    assert h.upload(rally, RALLY).type == ACCEPTED
    assert h.srv.plans[MISSION].count == len(mission)
    assert (h.srv.plans[FENCE].count, h.srv.plans[RALLY].count) == (3, 1)
    out = h.rx(M.MAVLink_mission_clear_all_message(1, 1, FENCE))
    assert out[0].type == ACCEPTED and out[0].mission_type == FENCE
    assert h.srv.plans[FENCE].count == 0 and h.srv.plans[MISSION].count == len(mission)


def test_fence_polygon_with_two_vertices_is_refused(h: Harness) -> None:
    fence = [MissionItem(seq=k, frame=0, command=5001, current=0, autocontinue=0, param1=2.0,
                         param2=0.0, param3=0.0, param4=0.0, x=473980000 + k, y=85460000, z=0.0,
                         mission_type=FENCE) for k in range(2)]
    h.rx(M.MAVLink_mission_count_message(1, 1, 2, FENCE, 0))
    out = h.rx(item_msg(fence[0]))
    assert out[0].get_type() == "MISSION_ACK" and out[0].type == ERROR


def test_item_of_another_mission_type_is_an_error(h: Harness,
                                                  mission: list[MissionItem]) -> None:
    h.rx(M.MAVLink_mission_count_message(1, 1, len(mission), 0, 0))
    wrong = MissionItem(**{**mission[0].__dict__, "mission_type": FENCE})
    out = h.rx(item_msg(wrong))
    assert out[0].get_type() == "MISSION_ACK" and out[0].type == ERROR


def test_count_zero_clears_and_set_current_checks_range(h: Harness,
                                                        mission: list[MissionItem]) -> None:
    h.upload(mission)
    h.rx(M.MAVLink_mission_set_current_message(1, 1, 2))
    assert h.current == 2
    h.rx(M.MAVLink_mission_set_current_message(1, 1, 99))
    assert h.current == 2 and "Not in list" in h.texts[-1]
    out = h.rx(M.MAVLink_mission_count_message(1, 1, 0, 0, 0))
    assert out[0].type == ACCEPTED and h.srv.plans[MISSION].count == 0


def _fence(n: int = 4) -> list[MissionItem]:
    return [MissionItem(seq=k, frame=0, command=5001, current=0, autocontinue=0, param1=n,
                        param2=0.0, param3=0.0, param4=0.0, x=473980000 + (k % 2) * 1000,
                        y=85460000 + (k // 2) * 1000, z=0.0, mission_type=FENCE)
            for k in range(n)]


def test_a_late_ack_of_the_mission_download_does_not_end_the_fence_download(
        h: Harness, mission: list[MissionItem]) -> None:
    """PX4 ends a download only on an ACK of its plan type: the mission download's final
    ACK arriving late (reordered) leaves the fence download running."""
    h.upload(mission)
    h.upload(_fence(), FENCE)
    h.rx(M.MAVLink_mission_request_list_message(1, 1, FENCE))
    assert h.rx(M.MAVLink_mission_request_int_message(1, 1, 0, FENCE))[0].seq == 0
    assert h.rx(M.MAVLink_mission_ack_message(1, 1, ACCEPTED, MISSION, 0)) == []
    out = h.rx(M.MAVLink_mission_request_int_message(1, 1, 1, FENCE))
    assert [(m.get_type(), m.seq, m.mission_type) for m in out] == [
        ("MISSION_ITEM_INT", 1, FENCE)]
    h.rx(M.MAVLink_mission_ack_message(1, 1, ACCEPTED, FENCE, 0))
    assert not h.srv.busy


def test_a_late_request_of_another_plan_type_is_ignored_in_a_download(
        h: Harness, mission: list[MissionItem]) -> None:
    h.upload(mission)
    h.upload(_fence(), FENCE)
    h.rx(M.MAVLink_mission_request_list_message(1, 1, FENCE))
    stale = M.MAVLink_mission_request_int_message(1, 1, len(mission) - 1, MISSION)
    assert h.rx(stale) == [] and h.srv.busy
    assert h.rx(M.MAVLink_mission_request_int_message(1, 1, 0, FENCE))[0].seq == 0


@pytest.mark.parametrize("result", [ACCEPTED, ERROR])
def test_an_upload_goes_on_after_an_ack_that_does_not_cancel_it(
        h: Harness, mission: list[MissionItem], result: int) -> None:
    """PX4 only logs an ACK other than CANCELLED / UNSUPPORTED during an upload (e.g. a late
    copy of a download's final ACCEPTED); CANCELLED ends it."""
    h.rx(M.MAVLink_mission_count_message(1, 1, len(mission), MISSION, 0))
    h.rx(item_msg(mission[0]))
    assert h.rx(M.MAVLink_mission_ack_message(1, 1, result, FENCE, 0)) == [] and h.srv.busy
    out = h.rx(item_msg(mission[1]))
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_REQUEST_INT", 2)]
    h.rx(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, MISSION, 0))
    assert not h.srv.busy and h.srv.plans[MISSION].count == 0


def test_a_late_item_of_the_mission_is_refused_and_the_fence_upload_goes_on(
        h: Harness, mission: list[MissionItem]) -> None:
    """PX4 answers an item of another plan type with ERROR without ending the transfer
    (a late copy of the mission's last item reaching the vehicle in the fence upload)."""
    h.upload(mission)
    fence = _fence()
    h.rx(M.MAVLink_mission_count_message(1, 1, len(fence), FENCE, 0))
    out = h.rx(item_msg(mission[-1]))
    assert [(m.get_type(), m.type, m.mission_type) for m in out] == [
        ("MISSION_ACK", ERROR, FENCE)]
    assert h.srv.busy
    for it in fence[:-1]:
        assert h.rx(item_msg(it))[-1].seq == it.seq + 1
    assert h.rx(item_msg(fence[-1]))[0].type == ACCEPTED
    assert h.srv.plans[FENCE].count == len(fence)
