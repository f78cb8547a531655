"""Mission client against the fake PX4/ArduPilot vehicle (issue 4 items 2, Reliability)."""

from __future__ import annotations

import math

import pytest

from mavlink_bridge.connection import MavConnection
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.link import LinkConfig, sim_pair
from mavlink_bridge.mission_client import (
    MissionClient,
    MissionTimeout,
    MissionTransferError,
    compare_plans,
    mission_result_name,
)
from mavlink_bridge.testing import FakeVehicle
from mission_planner.mission_items import MissionItem
from tests.mavlink_bridge.helpers import make_mission, sim_rig

BAD_LINK = dict(loss=0.2, dup=0.1, reorder=0.1, latency_ms=5.0, jitter_ms=2.0)


def test_hundred_uploads_over_bad_link_all_succeed_and_download_identical() -> None:
    """20 % loss each way + 10 % duplication + 10 % reordering: not one failure."""
    failures = []
    for seed in range(100):
        r = sim_rig(LinkConfig(seed=seed, **BAD_LINK))
        items = make_mission(50, salt=seed)
        result = r.client.upload(items)
        got = r.client.download()
        if compare_plans(items, got) or result.count != 50:
            failures.append(seed)
        assert r.vehicle.plans[0] == got
    assert failures == []


def test_uploads_back_to_back_on_one_bad_link() -> None:
    r = sim_rig(LinkConfig(seed=7, **BAD_LINK))
    for k in range(10):
        items = make_mission(30, salt=k)
        r.client.upload(items)
        assert compare_plans(items, r.client.download()) == []
    assert r.gcs.stats.received > 0 and r.client.stats.resends > 0


def test_upload_reports_opaque_id_and_progress() -> None:
    r = sim_rig()
    seen: list[tuple[int, int]] = []
    res = r.client.upload(make_mission(20), progress=lambda d, t: seen.append((d, t)))
    assert res.opaque_id == r.vehicle.opaque[0] != 0
    assert seen[0] == (0, 20) and seen[-1] == (20, 20)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_ardupilot_flavour_legacy_requests_and_home_at_seq0() -> None:
    r = sim_rig(LinkConfig(seed=3, **BAD_LINK), flavour="ardupilot")
    items = make_mission(25)
    r.client.upload(items)
    got = r.client.download()
    assert r.vehicle.stats.requests_sent > 0
    assert compare_plans(items, got, skip_home=True) == []
    assert got[0].x == r.vehicle.home[0]  # the vehicle overwrote seq 0 with its home
    assert compare_plans(items, got) != []


def test_lost_final_ack_px4_reacks_on_repeated_last_item() -> None:
    r = sim_rig(drop_final_acks=1)
    res = r.client.upload(make_mission(10))
    assert not res.recovered and res.opaque_id == r.vehicle.opaque[0]
    assert r.vehicle.stats.final_acks_suppressed == 1


def test_lost_final_ack_recovered_by_download_when_vehicle_never_reacks() -> None:
    r = sim_rig(flavour="ardupilot", drop_final_acks=1)
    items = make_mission(10)
    res = r.client.upload(items)
    assert res.recovered
    assert r.client.stats.recovered_by_download == 1


def test_vehicle_refusal_carries_mission_result_name() -> None:
    r = sim_rig(capacity=5)
    with pytest.raises(MissionTransferError) as exc:
        r.client.upload(make_mission(6))
    assert exc.value.result_name == "MAV_MISSION_NO_SPACE"
    assert "MAV_MISSION_NO_SPACE" in str(exc.value)


def test_unsupported_frame_rejected_mid_upload() -> None:
    items = make_mission(5)
    items[3] = MissionItem(3, 1, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0.0)  # LOCAL_NED
    r = sim_rig()
    with pytest.raises(MissionTransferError) as exc:
        r.client.upload(items)
    assert exc.value.result_name == "MAV_MISSION_UNSUPPORTED_FRAME"
    assert r.vehicle.plans[0] == []  # atomic: nothing replaced


def test_no_vehicle_times_out_after_retries() -> None:
    sched, a, _b = sim_pair()
    client = MissionClient(MavConnection(a, 245, 190), target_system=1)
    with pytest.raises(MissionTimeout):
        client.upload(make_mission(3))
    assert 7.0 <= sched.now() <= 9.0  # 5 retries x 1.5 s of silence
    # backoff 0.25, 0.5, 1.0, then the 1.5 s ceiling: a dead link is not flooded
    assert 5 <= client.stats.resends <= 8
    assert client.rtt.rto == 1.5


def test_fence_and_rally_kept_apart_from_mission() -> None:
    r = sim_rig(LinkConfig(seed=11, **BAD_LINK))
    mission = make_mission(8)
    fence = [MissionItem(i, 0, 5001, 0, 1, 4.0, 0, 0, 0, 473970000 + 100 * (i % 2),
                         85450000 + 100 * (i // 2), 0.0, 1) for i in range(4)]
    rally = [MissionItem(0, 3, 5100, 0, 1, 0, 0, 0, 0, 473975000, 85452000, 30.0, 2)]
    r.client.upload(mission)
    r.client.upload(fence)
    r.client.upload(rally)
    assert compare_plans(fence, r.client.download(1)) == []
    assert compare_plans(rally, r.client.download(2)) == []
    assert compare_plans(mission, r.client.download(0)) == []
    r.client.clear(1)
    assert r.client.download(1) == [] and len(r.client.download(0)) == 8


def test_empty_upload_clears() -> None:
    r = sim_rig()
    r.client.upload(make_mission(4))
    r.client.upload([])
    assert r.client.download() == []


def test_set_current_and_out_of_range() -> None:
    r = sim_rig(LinkConfig(seed=5, **BAD_LINK))
    r.client.upload(make_mission(6))
    r.client.set_current(4)
    with pytest.raises(MissionTransferError) as exc:
        r.client.set_current(40)
    assert exc.value.result_name == "MAV_RESULT_DENIED"


def test_stale_accepted_ack_does_not_end_upload_early() -> None:
    r = sim_rig()
    r.client.upload(make_mission(3))
    # a late duplicate of that ACK is already queued when the next upload starts
    r.veh.mav.mission_ack_send(245, 190, 0, 0, 1234)
    items = make_mission(12, salt=5)
    res = r.client.upload(items)
    assert res.opaque_id != 1234
    assert r.vehicle.plans[0] == items


def test_vehicle_stuck_in_download_is_released_before_upload() -> None:
    r = sim_rig()
    r.client.upload(make_mission(4))
    r.vehicle.state, r.vehicle.partner, r.vehicle.mtype = "sending", (245, 190), 0
    items = make_mission(7, salt=1)
    r.client.upload(items)
    assert r.vehicle.plans[0] == items


def test_mission_result_names() -> None:
    assert mission_result_name(0) == "MAV_MISSION_ACCEPTED"
    assert mission_result_name(13) == "MAV_MISSION_INVALID_SEQUENCE"
    assert mission_result_name(99) == "MAV_MISSION_RESULT(99)"


def test_compare_plans_tolerates_nan_and_rounding() -> None:
    a = make_mission(3)
    b = [MissionItem(**{**it.__dict__, "z": it.z + 1e-5, "current": 0}) for it in a]
    assert compare_plans(a, b) == []
    c = list(b)
    c[1] = MissionItem(**{**b[1].__dict__, "param1": 5.0})
    assert compare_plans(a, c) == ["item 1 param1: sent 0, vehicle has 5"]
    assert math.isnan(a[0].param4)


def test_items_must_be_numbered() -> None:
    r = sim_rig()
    items = make_mission(3)
    with pytest.raises(ValueError):
        r.client.upload([items[1], items[0]])


def test_upload_survives_hostile_bytes_injected_into_the_link() -> None:
    import random

    from mavlink_bridge.observations import PAYLOAD_TYPE_OBSERVATION

    r = sim_rig(LinkConfig(seed=21, **BAD_LINK))
    rng = random.Random(5)

    def inject() -> None:
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60)))
        r.veh_end.write(b"\xfd" + junk if rng.random() < 0.5 else junk)
        r.veh.mav.tunnel_send(245, 190, PAYLOAD_TYPE_OBSERVATION, 128, [0xFF] * 128)

    r.sched.every(0.01, inject)
    items = make_mission(40)
    r.client.upload(items)
    assert compare_plans(items, r.client.download()) == []
    s = r.gcs.stats
    assert s.garbage + s.bad_crc + s.malformed + s.truncated > 50


def test_legacy_float_mission_item_converted_to_int_item() -> None:
    from mavlink_bridge.dialect import mavlink
    from mavlink_bridge.mission_client import _item_from_msg

    msg = mavlink.MAVLink_mission_item_message(245, 190, 4, 3, 16, 0, 1, 0.0, 2.0, 0.0,
                                               float("nan"), 47.3977421, 8.5455938, 30.0, 0)
    it = _item_from_msg(msg, 0)
    assert (it.seq, it.frame, it.x, it.y, it.z) == (4, 3, 473977421, 85455938, 30.0)


def test_download_progress_counts_items() -> None:
    r = sim_rig()
    r.client.upload(make_mission(9))
    seen: list[tuple[int, int]] = []
    assert len(r.client.download(progress=lambda d, t: seen.append((d, t)))) == 9
    assert seen[0] == (0, 9) and seen[-1] == (9, 9)


def test_download_restarted_when_vehicle_aborts() -> None:
    r = sim_rig()
    r.client.upload(make_mission(6))
    orig = r.vehicle._on_mission_request_int
    hits = {"n": 0}

    def flaky(msg, sender, mtype) -> None:
        hits["n"] += 1
        if hits["n"] == 3:  # answer as PX4 does to an unexpected seq: ERROR, abort
            r.vehicle._ack(sender, mtype, 1)
            r.vehicle.state = "idle"
            return
        orig(msg, sender, mtype)

    r.vehicle._on_mission_request_int = flaky  # type: ignore[method-assign]
    assert r.client.download() == r.vehicle.plans[0]
    assert r.client.stats.download_restarts == 1


# ---------------------------------------------------------------- adaptive timing, restarts


def test_timeout_follows_the_measured_round_trip() -> None:
    r = sim_rig(LinkConfig(latency_ms=20.0))
    items = make_mission(10)
    r.client.upload(items)
    assert r.client.stats.resends == 0  # a 40 ms link, no loss: never timed out
    assert r.client.rtt.srtt == pytest.approx(0.04, abs=0.005)
    assert 0.04 < r.client.rtt.rto < 0.25  # below the spec's fixed 250 ms


def test_slow_link_raises_the_timeout_without_spurious_resends() -> None:
    r = sim_rig(LinkConfig(latency_ms=300.0))  # 600 ms round trip: over the 250 ms default
    items = make_mission(8)
    r.client.upload(items)
    first = r.client.stats.resends
    assert r.client.rtt.rto > 0.6
    r.client.upload(make_mission(8, salt=1))
    assert r.client.stats.resends == first  # once measured, no more early re-sends
    assert compare_plans(make_mission(8, salt=1), r.client.download()) == []


class _GivesUpOnce(FakeVehicle):
    """Answers ERROR at item 3 of the first upload (as after its own timeout)."""

    def __init__(self, *a, fail_times: int = 1, **kw) -> None:
        super().__init__(*a, **kw)
        self.fail_times = fail_times

    def _on_mission_item_int(self, msg, sender, mtype) -> None:
        if self.state == "receiving" and int(msg.seq) == 3 and self.fail_times > 0:
            self.fail_times -= 1
            self._ack(sender, mtype, 1)  # MAV_MISSION_ERROR
            self.state = "idle"
            return
        super()._on_mission_item_int(msg, sender, mtype)


def _rig_with(vehicle_cls, **kw):
    sched, a, b = sim_pair(LinkConfig())
    gcs, veh = MavConnection(a, 245, 190), MavConnection(b, 1, 1)
    vehicle = vehicle_cls(veh, **kw)
    vehicle.attach_sim(b)
    return vehicle, MissionClient(gcs, 1, 1)


def test_upload_starts_over_when_the_vehicle_gives_up() -> None:
    vehicle, client = _rig_with(_GivesUpOnce)
    items = make_mission(6)
    client.upload(items)
    assert client.stats.upload_restarts == 1
    assert vehicle.plans[0] == items


def test_restarts_are_bounded() -> None:
    vehicle, client = _rig_with(_GivesUpOnce, fail_times=100)
    with pytest.raises(MissionTransferError) as exc:
        client.upload(make_mission(6))
    assert exc.value.result_name == "MAV_MISSION_ERROR"
    assert exc.value.result == mavlink.MAV_MISSION_ERROR
    assert str(exc.value).startswith("mission upload: ")
    assert str(exc.value).endswith(" (3 restarts): vehicle answered MAV_MISSION_ERROR")
    assert client.stats.upload_restarts == client.timing.max_restarts == 3
    assert vehicle.plans[0] == []


def test_content_refusal_is_not_retried() -> None:
    r = sim_rig(capacity=3)
    with pytest.raises(MissionTransferError):
        r.client.upload(make_mission(5))
    assert r.client.stats.upload_restarts == 0


def test_lossy_uploads_of_mission_and_fence_with_verify_all_succeed() -> None:
    fence = [MissionItem(i, 0, 5001, int(i == 0), 0, 4.0, 0, 0, 0,
                         473970000 + 3000 * (i % 2), 85450000 + 3000 * (i // 2), 0.0, 1)
             for i in range(4)]
    mission = make_mission(6)
    for seed in range(40):
        r = sim_rig(LinkConfig(loss=0.2, dup=0.1, reorder=0.1, latency_ms=1.0, seed=seed))
        r.client.upload(mission)
        r.client.upload(fence)
        assert compare_plans(mission, r.client.download(0)) == [], seed
        assert compare_plans(fence, r.client.download(1)) == [], seed


def _recording(r, kind: str) -> list:
    """Record every `kind` message the fake vehicle receives (it still handles them)."""
    seen: list = []
    name = "_on_" + kind
    original = getattr(r.vehicle, name)

    def record(msg, *args):
        seen.append(msg)
        return original(msg, *args)

    setattr(r.vehicle, name, record)
    return seen


def test_set_current_sends_the_mission_command_with_its_fields() -> None:
    """MAV_CMD_DO_SET_MISSION_CURRENT (mavlink.io): param1 the seq, the others 0, first
    confirmation 0, to the vehicle's system and component."""
    r = sim_rig()
    r.client.upload(make_mission(6))
    cmds = _recording(r, "command_long")
    r.client.set_current(4)
    assert [(m.target_system, m.target_component, m.command, m.confirmation)
            for m in cmds] == [(1, 1, 224, 0)]
    assert [cmds[0].param1, cmds[0].param2, cmds[0].param3, cmds[0].param4, cmds[0].param5,
            cmds[0].param6, cmds[0].param7] == [4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def test_set_current_falls_back_to_the_legacy_message_after_three_commands() -> None:
    """A vehicle that never answers the command (MAVSDK's server): the command is sent
    with confirmation 0, 1, 2, then MISSION_SET_CURRENT, which it answers."""
    r = sim_rig()
    r.client.upload(make_mission(6))
    cmds: list = []
    r.vehicle._on_command_long = cmds.append  # heard, never answered
    legacy = _recording(r, "mission_set_current")
    r.client.set_current(3)
    assert [(m.command, m.confirmation, m.param1) for m in cmds] == [
        (224, 0, 3.0), (224, 1, 3.0), (224, 2, 3.0)]
    assert legacy and {(m.target_system, m.target_component, m.seq) for m in legacy} == {
        (1, 1, 3)}


def test_set_current_goes_legacy_at_once_when_the_command_is_unsupported() -> None:
    r = sim_rig()
    r.client.upload(make_mission(6))

    def unsupported(msg) -> None:
        r.vehicle.conn.mav.command_ack_send(int(msg.command), mavlink.MAV_RESULT_UNSUPPORTED,
                                            0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    r.vehicle._on_command_long = unsupported
    legacy = _recording(r, "mission_set_current")
    r.client.set_current(2)
    assert [(m.target_system, m.target_component, m.seq) for m in legacy] == [(1, 1, 2)]


@pytest.mark.parametrize(("call", "what"), [
    (lambda c: c.clear(), "mission clear"),
    (lambda c: c.clear(1), "fence clear"),
    (lambda c: c.clear(255), "all clear"),
    (lambda c: c.clear(7), "7 clear"),  # a type without a name: its number
    (lambda c: c.download(), "mission download"),
    (lambda c: c.download(7), "7 download"),
    (lambda c: c.set_current(3), "set current item 3"),
])
def test_a_silent_vehicle_times_out_naming_the_operation(call, what: str) -> None:
    _sched, a, _b = sim_pair()
    client = MissionClient(MavConnection(a, 245, 190), target_system=7)
    with pytest.raises(MissionTimeout) as exc:
        call(client)
    assert str(exc.value) == f"{what}: no answer from system 7 after 5 retries of 1.5 s"


def test_a_refused_set_current_names_the_operation() -> None:
    r = sim_rig()
    r.client.upload(make_mission(6))
    with pytest.raises(MissionTransferError) as exc:
        r.client.set_current(40)
    assert str(exc.value) == "set current item 40: vehicle answered MAV_RESULT_DENIED"


def test_a_two_second_blackout_mid_download_does_not_start_it_over() -> None:
    # every answer lost for 2 s: longer than the spec's 1.5 s, shorter than the 3 s of
    # silence after which a download is taken for abandoned and started from item 0
    from mavlink_bridge.link import LinkModel

    r = sim_rig()
    items = make_mission(40)
    r.client.upload(items)
    good = r.veh_end.model
    got: list[int] = []

    def progress(done: int, total: int) -> None:
        if done == 20 and not got:
            got.append(done)
            r.veh_end.model = LinkModel(LinkConfig(loss=1.0), 1)
            r.sched.call_later(2.0, lambda: setattr(r.veh_end, "model", good))

    assert compare_plans(items, r.client.download(progress=progress)) == []
    assert got == [20]
    assert r.client.stats.download_restarts == 0
    assert r.client.stats.waited_s >= 2.0


def _answering(r, *answers: tuple[int, int]):
    """A vehicle that answers each DO_SET_MISSION_CURRENT with `answers`, in order: a
    (command, result) pair is a COMMAND_ACK, (-1, seq) a MISSION_CURRENT(seq)."""

    def answer(msg) -> None:
        to = (msg.get_srcSystem(), msg.get_srcComponent())
        for command, value in answers:
            if command < 0:
                r.vehicle.conn.mav.mission_current_send(value, 6, 2, 2, 0, 0, 0)
            else:
                r.vehicle.conn.mav.command_ack_send(command, value, 0, 0, *to)

    r.vehicle._on_command_long = answer


@pytest.mark.parametrize("before", [
    (-1, 0),                                                   # another item is current
    (int(mavlink.MAV_CMD_COMPONENT_ARM_DISARM), int(mavlink.MAV_RESULT_ACCEPTED)),
    (int(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT), int(mavlink.MAV_RESULT_IN_PROGRESS)),
    (int(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT),
     int(mavlink.MAV_RESULT_TEMPORARILY_REJECTED)),
], ids=["other-item-current", "other-command-ack", "in-progress", "temporarily-rejected"])
def test_set_current_waits_past_answers_that_do_not_settle_it(before) -> None:
    """Neither another item's MISSION_CURRENT, nor an ACK of another command, nor "in
    progress" / "temporarily rejected" ends set_current: the refusal that follows does."""
    r = sim_rig()
    r.client.upload(make_mission(6))
    _answering(r, before, (int(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT),
                           int(mavlink.MAV_RESULT_DENIED)))
    with pytest.raises(MissionTransferError) as exc:
        r.client.set_current(3)
    assert str(exc.value) == "set current item 3: vehicle answered MAV_RESULT_DENIED"


def test_set_current_acknowledged_gives_a_round_trip_sample() -> None:
    r = sim_rig()
    r.client.upload(make_mission(6))
    before = r.client.rtt.samples
    r.client.set_current(2)
    assert r.client.rtt.samples == before + 1


def test_set_current_resends_the_legacy_message_once_the_command_is_unsupported() -> None:
    """After MAV_RESULT_UNSUPPORTED every resend is MISSION_SET_CURRENT, not the command."""
    r = sim_rig()
    r.client.upload(make_mission(6))
    cmds: list = []

    def unsupported(msg) -> None:
        cmds.append(msg)
        r.vehicle.conn.mav.command_ack_send(int(msg.command), mavlink.MAV_RESULT_UNSUPPORTED,
                                            0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    r.vehicle._on_command_long = unsupported
    legacy: list = []
    answer = r.vehicle._on_mission_set_current

    def second_heard(msg, *args) -> None:  # the first MISSION_SET_CURRENT is lost
        legacy.append(msg)
        if len(legacy) > 1:
            answer(msg, *args)

    r.vehicle._on_mission_set_current = second_heard
    r.client.set_current(4)
    assert len(cmds) == 1
    assert [m.seq for m in legacy] == [4, 4]


def _clear_answers(r, *answers: tuple[int, int]) -> None:
    """The vehicle answers MISSION_CLEAR_ALL with these MISSION_ACKs (type, result)."""

    def answer(msg, sender, mtype) -> None:
        for t, result in answers:
            r.vehicle._ack(sender, t, result)

    r.vehicle._on_mission_clear_all = answer


def test_a_refused_clear_names_the_operation_and_the_result() -> None:
    r = sim_rig()
    _clear_answers(r, (1, int(mavlink.MAV_MISSION_DENIED)))
    with pytest.raises(MissionTransferError) as exc:
        r.client.clear(1)
    assert str(exc.value) == "fence clear: vehicle answered MAV_MISSION_DENIED"
    assert (exc.value.operation, exc.value.result) == ("fence clear",
                                                       int(mavlink.MAV_MISSION_DENIED))


def test_clear_ignores_the_ack_of_another_plan_type() -> None:
    """A fence clear answered first by an ACK of the mission (type 0) goes on to its own."""
    r = sim_rig()
    _clear_answers(r, (0, int(mavlink.MAV_MISSION_ACCEPTED)),
                   (1, int(mavlink.MAV_MISSION_DENIED)))
    with pytest.raises(MissionTransferError, match="^fence clear: vehicle answered"):
        r.client.clear(1)


def test_clear_all_takes_an_ack_of_the_mission_type() -> None:
    """Some autopilots answer a clear of all types (255) with an ACK of type 0."""
    r = sim_rig()
    _clear_answers(r, (0, int(mavlink.MAV_MISSION_ACCEPTED)))
    r.client.clear(255)
    _clear_answers(r, (1, int(mavlink.MAV_MISSION_ACCEPTED)),
                   (0, int(mavlink.MAV_MISSION_DENIED)))
    with pytest.raises(MissionTransferError, match="^all clear: vehicle answered"):
        r.client.clear(255)


def test_clear_answered_gives_a_round_trip_sample() -> None:
    r = sim_rig()
    before = r.client.rtt.samples
    r.client.clear()
    assert r.client.rtt.samples == before + 1


def test_each_upload_recovered_by_download_is_counted_and_reported(caplog) -> None:
    """Two uploads whose final ACK is lost: both recovered, counted, progress at n of n,
    the result that of the type uploaded, with no opaque id (none was acknowledged)."""
    import logging

    r = sim_rig(flavour="ardupilot", drop_final_acks=2)
    calls: list[tuple[int, int]] = []
    with caplog.at_level(logging.INFO, logger="mavlink_bridge.mission_client"):
        first = r.client.upload(make_mission(10))
        second = r.client.upload(make_mission(7), progress=lambda d, t: calls.append((d, t)))
    assert (first.count, first.mission_type, first.opaque_id, first.recovered) == (
        10, 0, 0, True)
    assert (second.count, second.mission_type, second.opaque_id, second.recovered) == (
        7, 0, 0, True)
    assert calls[-1] == (7, 7)
    assert r.client.stats.recovered_by_download == 2
    assert "no final MISSION_ACK; downloading to check the upload" in caplog.messages


def test_an_item_sent_again_for_a_vehicle_re_request_gives_no_round_trip_sample() -> None:
    """Karn's rule for the vehicle's own re-requests: item 2 reaches the vehicle, which
    asks for it once more before asking for item 3 (as when its timer beat ours); the
    round trip from the first copy of item 2 to request 3 is two exchanges, not one, and
    must stay out of the estimate."""
    r = sim_rig(LinkConfig(latency_ms=5.0))
    samples: list[float] = []
    sample = r.client.rtt.sample

    def record(rtt: float) -> None:
        samples.append(rtt)
        sample(rtt)

    r.client.rtt.sample = record  # type: ignore[method-assign]
    receive = r.vehicle._on_mission_item_int
    asked_again = []

    def re_request_item_2(msg, sender, mtype) -> None:
        if int(msg.seq) == 2 and not asked_again:
            asked_again.append(True)
            r.vehicle._request()  # "lost" item 2: ask for it again at once
            return
        receive(msg, sender, mtype)

    r.vehicle._on_mission_item_int = re_request_item_2
    items = make_mission(6)
    r.client.upload(items)
    assert asked_again and r.vehicle.plans[0] == items
    assert samples and max(samples) < 0.015  # one round trip is 10 ms on this link


def _cancels_seen(r) -> list:
    """MISSION_ACK(OPERATION_CANCELLED)s the vehicle receives, with their arrival times."""
    seen: list = []
    handle = r.vehicle.handle

    def spy(msg) -> None:
        if (msg.get_type() == "MISSION_ACK"
                and int(msg.type) == mavlink.MAV_MISSION_OPERATION_CANCELLED):
            seen.append((r.sched.now(), int(msg.mission_type)))
        handle(msg)

    r.vehicle.handle = spy  # type: ignore[method-assign]
    return seen


def test_an_error_before_the_first_request_does_not_cancel_an_upload_the_vehicle_is_in(
        ) -> None:
    """The vehicle started the upload (its request lost) and refused a late item of the
    previous upload with ERROR: the re-sent MISSION_COUNT brings the request, and no
    cancel is sent (PX4 ends an upload on a CANCELLED of any plan type)."""
    r = sim_rig()
    r.client.upload(make_mission(4))
    cancels = _cancels_seen(r)
    count = r.vehicle._on_mission_count
    first = []

    def start_silently_then_refuse(msg, sender, mtype) -> None:
        if first:
            count(msg, sender, mtype)
            return
        first.append(True)
        request = r.vehicle._request
        r.vehicle._request = lambda: None  # type: ignore[method-assign]
        count(msg, sender, mtype)  # in the upload; its request is lost
        r.vehicle._request = request  # type: ignore[method-assign]
        r.vehicle._ack(sender, mtype, mavlink.MAV_MISSION_ERROR)

    r.vehicle._on_mission_count = start_silently_then_refuse
    items = make_mission(7, salt=1)
    r.client.upload(items)
    assert first and r.vehicle.plans[0] == items
    assert cancels == [] and r.client.stats.upload_restarts == 0


def test_a_vehicle_stuck_in_a_download_is_cancelled_and_the_count_waits_for_late_copies(
        ) -> None:
    """Refused twice before any request: the client cancels the download, and the next
    MISSION_COUNT leaves the link's reordering delay (reorder_hold) for a delayed copy of
    the cancel to arrive first."""
    r = sim_rig(LinkConfig(latency_ms=5.0))
    r.client.upload(make_mission(4))
    r.vehicle.state, r.vehicle.partner, r.vehicle.mtype = "sending", (245, 190), 0
    cancels = _cancels_seen(r)
    counts: list[float] = []
    count = r.vehicle._on_mission_count

    def record(msg, sender, mtype) -> None:
        counts.append(r.sched.now())
        count(msg, sender, mtype)

    r.vehicle._on_mission_count = record
    items = make_mission(7, salt=1)
    r.client.upload(items)
    assert r.vehicle.plans[0] == items
    assert cancels and len(counts) >= 3
    after = [t for t in counts if t > cancels[0][0]]
    assert after and after[0] - cancels[0][0] >= r.client.timing.reorder_hold - 1e-9


def test_a_late_request_of_another_plan_type_mid_upload_is_not_cancelled() -> None:
    """Once the vehicle asks for our items, a request of another plan type is a late copy
    (of the mission's last request during a fence upload): cancelling it would end ours."""
    r = sim_rig()
    r.client.upload(make_mission(5))
    cancels = _cancels_seen(r)
    request = r.vehicle._request
    late = []

    def with_a_late_copy() -> None:
        request()
        if r.vehicle.mtype == 1 and r.vehicle.expected == 1 and not late:
            late.append(True)
            r.vehicle.conn.mav.mission_request_int_send(245, 190, 4, 0)

    r.vehicle._request = with_a_late_copy  # type: ignore[method-assign]
    fence = [MissionItem(**{**it.__dict__, "command": 5001, "param1": 4.0, "frame": 0,
                            "mission_type": 1}) for it in make_mission(4, mission_type=1)]
    r.client.upload(fence)
    assert late and r.vehicle.plans[1] == fence and cancels == []


def test_an_abandoned_upload_starts_over_once_the_vehicle_was_silent_for_a_second() -> None:
    """The vehicle drops out of the upload after item 1 (a delayed cancel reached it): the
    client starts over when 4 re-sends went unanswered and 1 s passed since the last
    request, not at the next backed-off re-send, up to a second later."""
    from mavlink_bridge.mission_client import _GIVEN_UP_S

    r = sim_rig(LinkConfig(latency_ms=5.0))
    r.client.upload(make_mission(3))
    item = r.vehicle._on_mission_item_int
    dropped: list[float] = []
    counts: list[float] = []
    count = r.vehicle._on_mission_count

    def drop_out_after_item_1(msg, sender, mtype) -> None:
        if int(msg.seq) == 1 and not dropped:
            dropped.append(r.sched.now())
            r.vehicle.state = "idle"
            return
        item(msg, sender, mtype)

    def record(msg, sender, mtype) -> None:
        counts.append(r.sched.now())
        count(msg, sender, mtype)

    r.vehicle._on_mission_item_int = drop_out_after_item_1
    r.vehicle._on_mission_count = record
    items = make_mission(6, salt=2)
    r.client.upload(items)
    assert r.vehicle.plans[0] == items and r.client.stats.upload_restarts == 1
    last_request = dropped[0] - 0.005   # the request for item 1 reached the client then
    assert len(counts) == 2
    assert _GIVEN_UP_S <= counts[1] - 0.005 - last_request < _GIVEN_UP_S + 0.01


def test_an_abandoned_download_starts_over_after_its_silence_not_a_re_send_later() -> None:
    """The vehicle leaves the download after item 1 (a late ACK ended it): the client asks
    again from MISSION_REQUEST_LIST 3 s (2 ack timeouts) after the last item it got."""
    r = sim_rig(LinkConfig(latency_ms=5.0))
    r.client.upload(make_mission(5))
    request = r.vehicle._on_mission_request_int
    left: list[float] = []
    lists: list[float] = []
    listing = r.vehicle._on_mission_request_list

    def leave_after_item_1(msg, sender, mtype) -> None:
        request(msg, sender, mtype)
        if int(msg.seq) == 1 and not left:
            left.append(r.sched.now())
            r.vehicle.state = "idle"

    def record(msg, sender, mtype) -> None:
        lists.append(r.sched.now())
        listing(msg, sender, mtype)

    r.vehicle._on_mission_request_int = leave_after_item_1
    r.vehicle._on_mission_request_list = record
    assert len(r.client.download()) == 5 and r.client.stats.download_restarts == 1
    silence = 2.0 * r.client.timing.ack_timeout
    heard = left[0] + 0.005   # item 1 reached the client
    assert len(lists) == 2
    assert silence <= lists[1] - 0.005 - heard < silence + 0.01
