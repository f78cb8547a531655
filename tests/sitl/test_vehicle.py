"""One vehicle over real UDP with a pymavlink ground station (MAVLINK.md sections 4, 9)."""

from __future__ import annotations

import math
import time
from typing import Any

import pytest

from mavlink_bridge.dialect import mavlink as M
from mission_planner.geodesy import georef_for
from mission_planner.mission_builder import build_mission
from mission_planner.scenario import Scenario
from sitl.fleet import Fleet, FleetOptions
from sitl.testing import SitlFleet
from sitl.wire import plan_crc32
from tests.sitl.helpers import Gcs

pytestmark = pytest.mark.timeout(60)


def test_heartbeat_is_px4(fleet: SitlFleet, gcs: Gcs) -> None:
    hb = gcs.wait("HEARTBEAT")
    assert hb is not None
    assert (hb.autopilot, hb.type, hb.get_srcSystem(), hb.get_srcComponent()) == (12, 2, 1, 1)
    assert hb.base_mode & 1 and not hb.base_mode & 128
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER
    assert hb.system_status == 3  # STANDBY


def test_every_command_is_acked_unknown_ones_unsupported(fleet: SitlFleet, gcs: Gcs) -> None:
    ack = gcs.command(1, 31999)
    assert ack is not None and ack.result == 3  # MAV_RESULT_UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (245, 190)
    ack = gcs.command(1, M.MAV_CMD_REQUEST_MESSAGE, 148)  # REQUEST_MESSAGE AUTOPILOT_VERSION
    assert ack.result == 0
    av = gcs.wait("AUTOPILOT_VERSION")
    for bit in (4, 8, 8192, 16384, 32768):
        assert av.capabilities & bit
    assert gcs.command(1, M.MAV_CMD_REQUEST_MESSAGE, 242).result == 0  # HOME_POSITION
    home = gcs.wait("HOME_POSITION")
    lat, lon = georef_for(fleet.scenario.grid).cell_center(fleet.scenario.fleet.uavs[0].start)
    assert (home.latitude, home.longitude) == (round(lat * 1e7), round(lon * 1e7))
    assert gcs.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 245, 1e6).result == 0
    assert gcs.command(1, M.MAV_CMD_REQUEST_MESSAGE, 300).result == 0
    assert gcs.wait("PROTOCOL_VERSION").max_version == 200


def test_command_for_another_system_is_ignored(inproc_fleet: Fleet, gcs: Gcs) -> None:
    assert gcs.command(7, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout=0.5) is None
    assert inproc_fleet.vehicles[0].stats.rx_not_for_us == 1


def test_upload_download_roundtrip_and_mission_current(fleet: SitlFleet, gcs: Gcs,
                                                       small: Scenario) -> None:
    items = build_mission(small, 1, [(0, 2), (1, 2), (2, 3), (3, 3), (4, 3)]).items
    ack = gcs.upload(1, items)
    assert ack is not None and ack.type == 0 and ack.opaque_id == plan_crc32(items)
    got = gcs.download(1)
    assert got is not None
    down, count = got
    assert down == items and count.opaque_id == ack.opaque_id
    assert fleet.mission(1) == items  # and the simulator holds just that
    mc = gcs.wait("MISSION_CURRENT", pred=lambda m: m.total == len(items))
    assert mc.mission_id == ack.opaque_id and mc.mission_state == 2  # NOT_STARTED
    assert gcs.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 2).result == 0  # DO_SET_MISSION_CURRENT
    assert gcs.wait("MISSION_CURRENT", pred=lambda m: m.seq == 2) is not None
    ack2 = gcs.upload(1, items)  # identical: the current item is kept
    assert ack2.opaque_id == ack.opaque_id
    assert gcs.wait("MISSION_CURRENT", timeout=3).seq == 2
    # not in the mission
    assert gcs.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 99).result == M.MAV_RESULT_DENIED


def test_arm_start_fly_to_completion(fleet: SitlFleet, gcs: Gcs, small: Scenario) -> None:
    items = build_mission(small, 1, [(0, 2), (1, 2), (2, 2)]).items
    assert gcs.upload(1, items).type == 0
    assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == 0
    assert gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == 0  # DO_SET_MODE AUTO.MISSION
    done = gcs.wait("MISSION_CURRENT", timeout=30, pred=lambda m: m.mission_state == 5)
    assert done is not None
    reached = sorted({m.seq for m in gcs.log if m.get_type() == "MISSION_ITEM_REACHED"})
    assert reached == list(range(len(items)))
    ext = gcs.wait("EXTENDED_SYS_STATE", timeout=5, pred=lambda m: m.landed_state == 1)
    assert ext is not None
    disarmed = gcs.wait("HEARTBEAT", timeout=10, pred=lambda m: not m.base_mode & 128)
    assert disarmed is not None  # auto-disarm after landing
    st = fleet.state(1)
    assert st.complete and st.on_ground and not st.armed


def test_disarm_in_air_is_denied_and_takeoff_needs_arming(fleet: SitlFleet, gcs: Gcs) -> None:
    assert (gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result
            == M.MAV_RESULT_TEMPORARILY_REJECTED)
    assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == 0
    assert gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == 0
    assert gcs.wait("EXTENDED_SYS_STATE", timeout=10,
                    pred=lambda m: m.landed_state == 2) is not None
    assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0).result == 2  # DENIED in the air
    assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0).result == 0  # forced


def test_telemetry_streams_arrive(fleet: SitlFleet, gcs: Gcs) -> None:
    seen: set[str] = set()
    want = {"GLOBAL_POSITION_INT", "ATTITUDE", "SYS_STATUS", "EXTENDED_SYS_STATE",
            "HOME_POSITION", "HEARTBEAT", "MISSION_CURRENT"}
    deadline = time.monotonic() + 30.0  # generous: the first of each stream arrives early
    while not want <= seen and time.monotonic() < deadline:
        seen.update(m.get_type() for m in gcs.collect(0.1))
    assert want <= seen
    gpi = next(m for m in gcs.log if m.get_type() == "GLOBAL_POSITION_INT")
    lat, lon = georef_for(fleet.scenario.grid).cell_center(fleet.scenario.fleet.uavs[0].start)
    assert abs(gpi.lat - lat * 1e7) <= 1 and abs(gpi.lon - lon * 1e7) <= 1


def _msg(name: str, *args: Any) -> Any:
    return getattr(M, f"MAVLink_{name}_message")(*args)


def test_mission_ack_unsupported_from_gcs_switches_to_legacy_requests(fleet: SitlFleet,
                                                                      gcs: Gcs) -> None:
    gcs.send(_msg("mission_count", 1, 1, 3, 0, 0))
    assert gcs.wait("MISSION_REQUEST_INT") is not None
    gcs.send(_msg("mission_ack", 1, 1, 3, 0, 0))  # UNSUPPORTED: the GCS wants float items
    req = gcs.wait("MISSION_REQUEST")
    assert req is not None and req.seq == 0


def test_upload_survives_a_lossy_fake_link(small: Scenario, gcs: Gcs) -> None:
    from mavlink_bridge.link import LinkConfig

    n = len(small.fleet.uavs)
    link = LinkConfig(loss=0.3, dup=0.1, reorder=0.1, latency_ms=2.0, seed=3)
    f = Fleet(small, FleetOptions(speedup=5.0, local_ports=(0,) * n,
                                  remote_ports=(gcs.port,) + (9,) * (n - 1),
                                  telemetry_cap_hz=1.0, link=link, retry_s=0.05))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    items = build_mission(small, 1, [(0, 2), (1, 2), (2, 3), (3, 3), (4, 3)]).items
    with f:
        for _ in range(20):  # the GCS re-sends MISSION_COUNT until the vehicle asks
            gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0, 0))
            if gcs.wait("MISSION_REQUEST_INT", timeout=0.5) is not None:
                break
        served = 0
        while f.vehicles[0].server.plans[0].count == 0 and served < 400:
            m = gcs.wait("MISSION_REQUEST_INT", timeout=2.0)
            if m is None:
                break
            served += 1
            gcs.send(_item(items[m.seq]))
        assert f.vehicles[0].server.plans[0].items == tuple(items)
        assert f.stats.link_dropped > 0  # the link really lost packets


def _item(it: Any) -> Any:
    from tests.sitl.helpers import item_msg

    return item_msg(it)


def test_parameters_list_read_and_set(small: Scenario) -> None:
    import struct

    from sitl.vehicle import Vehicle
    from tests.sitl.helpers import parse

    v = Vehicle(small, small.fleet.uavs[0], 1)
    mav = M.MAVLink(None, 245, 190)

    def rx(msg: Any) -> list[Any]:
        v.receive(msg.pack(mav), 0.0)
        return [m for d in v.take_datagrams() for m in parse(d) if m.get_type() == "PARAM_VALUE"]

    values = rx(M.MAVLink_param_request_list_message(1, 1))
    names = [m.param_id for m in values]
    assert "MIS_TAKEOFF_ALT" in names and "GF_ACTION" in names
    assert [m.param_index for m in values] == list(range(len(values)))
    assert {m.param_count for m in values} == {len(values)}
    out = rx(M.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 12.0, 9))
    assert out[0].param_value == 12.0 and v.nav.takeoff_alt_default == 12.0
    three = struct.unpack("<f", struct.pack("<i", 3))[0]  # INT32 carried bytewise, as PX4
    out = rx(M.MAVLink_param_set_message(1, 1, b"GF_ACTION", three, 6))
    assert struct.unpack("<i", struct.pack("<f", out[0].param_value))[0] == 3
    assert v.nav.fence_action == "rtl"
    out = rx(M.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", -5.0, 9))  # out of range
    assert out[0].param_value == 12.0
    assert rx(M.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9)) == []
    out = rx(M.MAVLink_param_request_read_message(1, 1, b"NAV_ACC_RAD", -1))
    assert out[0].param_id == "NAV_ACC_RAD" and out[0].param_value == 2.0
    assert v.params.rejected == 2


def test_gcs_link_carries_the_stream_and_shares_one_transfer(small: Scenario) -> None:
    api, qgc = Gcs(), Gcs(sysid=255, compid=190)
    n = len(small.fleet.uavs)
    f = Fleet(small, FleetOptions(speedup=5.0, local_ports=(0,) * n,
                                  remote_ports=(api.port,) + (9,) * (n - 1),
                                  telemetry_cap_hz=1.0, gcs_base_port=0,
                                  gcs_remote=("127.0.0.1", qgc.port)))
    try:
        with f:
            api.peer = ("127.0.0.1", f.local_ports[0])
            qgc.peer = ("127.0.0.1", f.gcs_ports[0])
            hb = qgc.wait("HEARTBEAT", pred=lambda m: m.get_srcSystem() == 1)
            assert hb is not None and hb.autopilot == 12
            assert qgc.wait("HEARTBEAT", pred=lambda m: m.get_srcSystem() == 3) is not None
            ack = qgc.command(1, 31999)
            assert ack is not None and ack.target_system == 255
            api.send(M.MAVLink_mission_count_message(1, 1, 4, 0, 0))
            assert api.wait("MISSION_REQUEST_INT") is not None
            qgc.send(M.MAVLink_mission_count_message(1, 1, 2, 0, 0))  # busy: the API's upload
            err = qgc.wait("MISSION_ACK", pred=lambda m: m.target_system == 255)
            assert err is not None and err.type == 1
    finally:
        api.close()
        qgc.close()


def test_request_message_answers_streams_with_contiguous_sequence(small: Scenario) -> None:
    from sitl.vehicle import Vehicle
    from tests.sitl.helpers import parse

    v = Vehicle(small, small.fleet.uavs[0], 1)
    mav = M.MAVLink(None, 245, 190)
    for mid in (33, 30, 1, 245, 42, 0, 148, 242):
        v.receive(M.MAVLink_command_long_message(1, 1, 512, 0, mid, 0, 0, 0, 0, 0, 0)
                  .pack(mav), 0.0)
    msgs = [m for d in v.take_datagrams() for m in parse(d)]
    kinds = [m.get_type() for m in msgs]
    for name in ("GLOBAL_POSITION_INT", "ATTITUDE", "SYS_STATUS", "EXTENDED_SYS_STATE",
                 "MISSION_CURRENT", "HEARTBEAT", "AUTOPILOT_VERSION", "HOME_POSITION"):
        assert name in kinds
    assert kinds.count("COMMAND_ACK") == 8
    seqs = [m.get_seq() for m in msgs]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # no gap, nothing reused


# --------------------------------------------------------------- protocol timers, no sockets

def _sent(v: Any, kind: str) -> list[Any]:
    parser = M.MAVLink(None, 0, 0)
    return [m for d in v.take_datagrams() for m in parser.parse_buffer(d) or []
            if m.get_type() == kind]


def _timer_run(small: Scenario, opts: Any) -> tuple[list[float], float | None]:
    """Start an upload, go silent after item 0; (times of re-requests, time it gave up)."""
    from sitl.vehicle import Vehicle

    v = Vehicle(small, small.fleet.uavs[0], 1, opts)
    items = build_mission(small, 1, [(0, 2), (1, 2), (2, 3)]).items
    gcs = M.MAVLink(None, 245, 190)
    t0 = 50.0
    v.receive(M.MAVLink_mission_count_message(1, 1, len(items), 0, 0).pack(gcs), t0)
    first = items[0]
    v.receive(M.MAVLink_mission_item_int_message(
        1, 1, 0, first.frame, first.command, first.current, first.autocontinue, first.param1,
        first.param2, first.param3, first.param4, first.x, first.y, first.z, 0).pack(gcs), t0)
    assert [m.seq for m in _sent(v, "MISSION_REQUEST_INT")] == [0, 1]
    resent: list[float] = []
    gave_up = None
    dt = 0.005
    for k in range(1, int(12.0 / dt)):
        now = t0 + k * dt
        v.step(k * dt, dt, now)
        resent += [now for m in _sent(v, "MISSION_REQUEST_INT") if m.seq == 1]
        if gave_up is None and not v.server.busy:
            gave_up = now
    return resent, gave_up


@pytest.mark.parametrize(("retry", "timeout"), [(None, None), (0.6, 2.0)])
def test_vehicle_options_drive_the_mission_protocol_timers(small: Scenario, retry, timeout):
    """With PX4's fixed timer the vehicle re-requests every VehicleOptions.retry_s (PX4:
    250 ms) and gives up after VehicleOptions.timeout_s (PX4: 5 s) of silence."""
    from sitl.vehicle import VehicleOptions

    opts = VehicleOptions(adaptive_retry=False) if retry is None else VehicleOptions(
        retry_s=retry, timeout_s=timeout, adaptive_retry=False)
    want_retry, want_timeout = (0.25, 5.0) if retry is None else (retry, timeout)
    resent, gave_up = _timer_run(small, opts)
    assert resent, "no re-request at all"
    gaps = [b - a for a, b in zip([50.0, *resent], resent, strict=False)]
    assert all(g == pytest.approx(want_retry, abs=0.006) for g in gaps), gaps
    assert gave_up == pytest.approx(50.0 + want_timeout, abs=0.006)
    assert len(resent) == int(want_timeout / want_retry)


def test_adaptive_timer_backs_off_to_retry_s_and_still_gives_up_after_timeout_s(
        small: Scenario) -> None:
    from sitl.vehicle import VehicleOptions

    resent, gave_up = _timer_run(small, VehicleOptions(retry_s=0.6, timeout_s=2.0))
    gaps = [b - a for a, b in zip([50.0, *resent], resent, strict=False)]
    assert gaps[0] < 0.05  # item 0 answered its request at once: the RTO starts at its floor
    assert all(g <= 0.6 + 0.006 for g in gaps), gaps
    assert gaps[-1] == pytest.approx(0.6, abs=0.006)  # backed off to the ceiling
    assert gave_up == pytest.approx(52.0, abs=0.006)


def test_fleet_options_reach_each_vehicles_protocol_timers(small: Scenario) -> None:
    f = Fleet(small, FleetOptions(local_ports=(0, 0, 0), remote_ports=(9, 9, 9),
                                  retry_s=0.7, timeout_s=3.5))
    try:
        assert [(v.server.retry_s, v.server.timeout_s) for v in f.vehicles] == [(0.7, 3.5)] * 3
        assert all(v.opts.retry_s == 0.7 for v in f.vehicles)
    finally:
        f.close()
