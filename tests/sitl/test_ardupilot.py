"""The SITL in ArduPilot mode over real UDP: what a GCS sees of an ArduCopter vehicle."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

import sitl.ardupilot_mission as ap_mission
from mavlink_bridge.dialect import mavlink as M
from mavplan.cli import main
from mission_planner.autopilot_storage import stored_plan
from mission_planner.mission_builder import build_mission
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import Cell, Scenario
from mission_planner.wpl_file import write_wpl
from sitl.ardupilot import AUTO, GUIDED, STABILIZE
from sitl.fleet import Fleet, FleetOptions
from tests.sitl.helpers import Gcs, item_msg

pytestmark = pytest.mark.timeout(120)

PATH: list[Cell] = [(0, 2), (1, 2), (2, 2), (3, 2), (4, 2), (5, 2), (6, 2), (7, 2)]
READY_S = 4.0
PRE_ARM = 32 | 0x200000 | 0x10000000


def _fleet(sc: Scenario, gcs: Gcs, autopilot: tuple[str, ...] = ("ardupilot",),
           speedup: float = 20.0, **kw: Any) -> Fleet:
    n = len(sc.fleet.uavs)
    f = Fleet(sc, FleetOptions(speedup=speedup, local_ports=(0,) * n,
                               remote_ports=(gcs.port,) + (9,) * (n - 1),
                               telemetry_cap_hz=2.0, autopilot=autopilot,
                               **{"ready_after_s": READY_S, **kw}))
    gcs.peer = ("127.0.0.1", f.local_ports[0])
    return f


@pytest.fixture
def ap(small: Scenario, gcs: Gcs) -> Iterator[Fleet]:
    f = _fleet(small, gcs)
    f.start()
    yield f
    f.stop()


def _wait_ready(gcs: Gcs) -> None:
    m = gcs.wait("SYS_STATUS", timeout=30,
                 pred=lambda m: m.onboard_control_sensors_health & PRE_ARM == PRE_ARM)
    assert m is not None, "pre-arm health never became ready"


def _upload(gcs: Gcs, items: list[MissionItem]) -> tuple[Any, set[str]]:
    """Upload answering whatever the vehicle requests; (final ACK, request types seen)."""
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0, 0))
    kinds: set[str] = set()
    while True:
        m = gcs.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 10.0)
        if m is None or m.get_type() == "MISSION_ACK":
            return m, kinds
        kinds.add(m.get_type())
        gcs.send(item_msg(items[m.seq], (1, 1)))


def _said(gcs: Gcs, words: str) -> bool:
    """A STATUSTEXT with `words` came (it goes out just before the COMMAND_ACK)."""
    gcs.collect(0.2)
    return any(words in m.text for m in gcs.log if m.get_type() == "STATUSTEXT")


def _mode(gcs: Gcs, mode: int) -> Any:
    return gcs.command(1, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)


def _start(gcs: Gcs, items: list[MissionItem]) -> None:
    _wait_ready(gcs)
    assert _upload(gcs, items)[0].type == M.MAV_MISSION_ACCEPTED
    assert _mode(gcs, GUIDED).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(1, M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED


def test_heartbeat_is_arducopter_and_modes_are_copter_numbers(ap: Fleet, gcs: Gcs) -> None:
    hb = gcs.wait("HEARTBEAT", timeout=10)
    assert (hb.autopilot, hb.type, hb.custom_mode) == (
        M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR, STABILIZE)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    _wait_ready(gcs)
    assert _mode(gcs, GUIDED).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", timeout=10, pred=lambda m: m.custom_mode == GUIDED)
    gcs.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5))  # LOITER
    ack = gcs.wait("COMMAND_ACK", timeout=5,
                   pred=lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", timeout=10, pred=lambda m: m.custom_mode == 5)
    assert _mode(gcs, 99).result == M.MAV_RESULT_FAILED  # not a copter mode


def test_upload_before_ready_is_no_space_then_accepted(ap: Fleet, gcs: Gcs,
                                                       small: Scenario) -> None:
    items = build_mission(small, 1, PATH, "ardupilot").items
    ack, kinds = _upload(gcs, items)
    assert ack is not None and ack.type == M.MAV_MISSION_NO_SPACE and not kinds
    _wait_ready(gcs)
    ack, kinds = _upload(gcs, items)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    assert kinds == {"MISSION_REQUEST"}  # ArduPilot asks with the legacy request


def test_arming_refused_until_pre_arm_ready(small: Scenario, gcs: Gcs) -> None:
    # STABILIZE's checks pass after 20 s, the position after 40 s (simulated): 1 s and 2 s
    f = _fleet(small, gcs, speedup=20.0, ready_after_s=40.0)
    with f:
        gps = gcs.wait("GPS_RAW_INT", timeout=10)
        assert gps is not None and gps.fix_type < 3
        ack = gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_FAILED
        assert _said(gcs, "PreArm")
        assert _mode(gcs, GUIDED).result == M.MAV_RESULT_FAILED  # no position yet
        assert _said(gcs, "requires position")
        # the pre-arm bit of STABILIZE turns healthy before there is a position
        early = gcs.wait("SYS_STATUS", timeout=30,
                         pred=lambda m: m.onboard_control_sensors_health & 0x10000000)
        assert early is not None and not early.onboard_control_sensors_health & 32
        _wait_ready(gcs)
        assert gcs.wait("GPS_RAW_INT", timeout=10, pred=lambda m: m.fix_type >= 3)
        assert _mode(gcs, AUTO).result == M.MAV_RESULT_FAILED  # no mission yet
        assert _mode(gcs, GUIDED).result == M.MAV_RESULT_ACCEPTED
        ack = gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait("HEARTBEAT", timeout=10,
                        pred=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def test_armed_on_the_ground_without_takeoff_disarms_after_disarm_delay(
        ap: Fleet, gcs: Gcs) -> None:
    _wait_ready(gcs)
    assert _mode(gcs, GUIDED).result == M.MAV_RESULT_ACCEPTED
    before = ap.t  # simulated time before the arm command
    assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", timeout=30,
                    pred=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert ap.t - before >= 10.0  # DISARM_DELAY, simulated seconds
    assert _said(gcs, "Disarming")


def test_download_returns_arducopter_stored_form_with_home_at_seq_0(
        ap: Fleet, gcs: Gcs, small: Scenario) -> None:
    items = build_mission(small, 1, PATH, "ardupilot").items
    _wait_ready(gcs)
    assert _upload(gcs, items)[0].type == M.MAV_MISSION_ACCEPTED
    got = gcs.download(1)
    assert got is not None
    back, count = got
    home_ll = ap.vehicles[0].home_latlon
    assert back == stored_plan(items, "ardupilot", (*home_ll, 0.0))
    assert back != items  # NAN yaw, acceptance radius and speed param4 are not kept
    wp = next(it for it in back if it.command == M.MAV_CMD_NAV_WAYPOINT and it.seq > 0)
    assert (wp.param2, wp.param4) == (0.0, 0.0)
    # the legacy request is answered with the legacy item (degrees as floats)
    gcs.send(M.MAVLink_mission_request_message(1, 1, 3, 0))
    legacy = gcs.wait("MISSION_ITEM", timeout=5)
    assert legacy is not None and abs(legacy.x - back[3].x / 1e7) < 1e-5


def test_failed_upload_leaves_a_partly_overwritten_mission(ap: Fleet, gcs: Gcs,
                                                          small: Scenario) -> None:
    old = build_mission(small, 1, PATH, "ardupilot").items  # home, takeoff, speed, wp, land
    _wait_ready(gcs)
    assert _upload(gcs, old)[0].type == M.MAV_MISSION_ACCEPTED
    new = build_mission(small, 2, [(0, 6), (1, 7), (2, 6), (3, 7)], "ardupilot").items
    assert len(new) > len(old)
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(new), 0, 0))
    for seq in (0, 1):
        req = gcs.wait("MISSION_REQUEST", timeout=5, pred=lambda m, s=seq: m.seq == s)
        assert req is not None
        gcs.send(item_msg(new[seq], (1, 1)))
    assert gcs.wait("MISSION_REQUEST", timeout=5, pred=lambda m: m.seq == 2) is not None
    gcs.send(item_msg(new[3], (1, 1)))  # out of sequence: refused, the upload goes on
    ack = gcs.wait("MISSION_ACK", timeout=5)
    assert ack is not None and ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    gcs.send(item_msg(replace(new[2], param1=float("nan")), (1, 1)))  # refused: upload ends
    ack = gcs.wait("MISSION_ACK", timeout=5)
    assert ack is not None and ack.type == M.MAV_MISSION_INVALID_PARAM1
    got = gcs.download(1)
    assert got is not None
    back = got[0]
    home = (*ap.vehicles[0].home_latlon, 0.0)
    want = stored_plan(new[:2] + old[2:], "ardupilot", home)
    assert back == [replace(it, seq=k) for k, it in enumerate(want)]


def test_guided_arm_mission_start_flies_to_the_end_and_lands(ap: Fleet, gcs: Gcs,
                                                              small: Scenario) -> None:
    build = build_mission(small, 1, PATH, "ardupilot")
    _start(gcs, build.items)
    last_wp = build.first_waypoint_seq + len(build.waypoint_cells) - 1
    assert gcs.wait("MISSION_ITEM_REACHED", timeout=60, pred=lambda m: m.seq == last_wp)
    assert gcs.wait("HEARTBEAT", timeout=60,
                    pred=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    v = ap.vehicles[0]
    assert v.stats.sensed_cells == PATH
    reached = [m.seq for m in gcs.log if m.get_type() == "MISSION_ITEM_REACHED"]
    assert len(reached) == len(set(reached))  # once each, no repeats
    assert len(build.items) - 1 not in reached  # NAV_LAND: lands and disarms silently
    assert not _said(gcs, "Disarmed by") and _said(gcs, "Disarming motors")
    # the disarm resets the mission: restarted at item 1, disarmed
    mc = gcs.wait("MISSION_CURRENT", timeout=10)
    assert mc is not None and (mc.seq, mc.mission_state) == (1, M.MISSION_STATE_ACTIVE)
    assert not [m for m in gcs.log if m.get_type() == "MISSION_CURRENT"
                and m.mission_state == M.MISSION_STATE_COMPLETE]  # never COMPLETE


def test_missing_takeoff_refuses_auto_on_the_ground(ap: Fleet, gcs: Gcs,
                                                    small: Scenario) -> None:
    items = [it for it in build_mission(small, 1, PATH, "ardupilot").items
             if it.command != M.MAV_CMD_NAV_TAKEOFF]
    items = [replace(it, seq=k) for k, it in enumerate(items)]
    _wait_ready(gcs)
    assert _upload(gcs, items)[0].type == M.MAV_MISSION_ACCEPTED
    assert _mode(gcs, GUIDED).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(1, M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_FAILED
    assert _said(gcs, "Missing Takeoff")


def test_mission_swap_in_flight_with_set_current_has_no_turn_back(
        small: Scenario, gcs: Gcs) -> None:
    f = _fleet(small, gcs, speedup=5.0)
    with f:
        _start(gcs, build_mission(small, 1, PATH, "ardupilot").items)
        v = f.vehicles[0]
        end = time.monotonic() + 60
        while (1, 2) not in v.stats.sensed_cells and time.monotonic() < end:
            time.sleep(0.01)
        # re-plan three cells ahead: on to (4, 2), then bend north-east to (7, 5)
        new_path: list[Cell] = [(4, 2), (5, 3), (6, 4), (7, 5)]
        new = build_mission(small, 1, new_path, "ardupilot", include_takeoff=False)
        ack, _ = _upload(gcs, new.items)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
        first = new.first_waypoint_seq
        ack = gcs.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, first)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait("MISSION_CURRENT", timeout=10, pred=lambda m: m.seq == first
                        and m.mission_state == M.MISSION_STATE_ACTIVE)
        last = first + len(new.waypoint_cells) - 1
        assert gcs.wait("MISSION_ITEM_REACHED", timeout=60, pred=lambda m: m.seq == last)
    # every cell once, in order: no pause, no turn-back
    assert v.stats.sensed_cells == PATH[:5] + new_path[1:]


def test_upload_in_flight_restarts_the_running_index_from_the_new_mission(
        small: Scenario, gcs: Gcs) -> None:
    f = _fleet(small, gcs, speedup=5.0)
    with f:
        build = build_mission(small, 1, PATH, "ardupilot")  # ..., 3 wp (7, 2), 4 land
        _start(gcs, build.items)
        v = f.vehicles[0]
        end = time.monotonic() + 60
        while (1, 2) not in v.stats.sensed_cells and time.monotonic() < end:
            time.sleep(0.01)
        new = build_mission(small, 1, [(3, 2), (5, 4)], "ardupilot", include_takeoff=False)
        assert new.items[3].command == M.MAV_CMD_NAV_WAYPOINT  # 2 wp (3, 2), 3 wp (5, 4)
        assert _upload(gcs, new.items)[0].type == M.MAV_MISSION_ACCEPTED
        gcs.collect(0.2)
        assert [m.severity for m in gcs.log if m.get_type() == "STATUSTEXT" and
                "Auto mission changed, restarted command" in m.text][-1:] == [
                    M.MAV_SEVERITY_CRITICAL]
        assert gcs.wait("MISSION_ITEM_REACHED", timeout=60, pred=lambda m: m.seq == 3)
        u, w = v.nav.st.x / small.grid.cell_size_m, v.nav.st.y / small.grid.cell_size_m
    assert (int(u), int(w)) == (5, 4)  # item 3 of the new mission, not (7, 2) of the old


def test_set_current_out_of_range_fails(ap: Fleet, gcs: Gcs, small: Scenario) -> None:
    items = build_mission(small, 1, PATH, "ardupilot").items
    _wait_ready(gcs)
    assert _upload(gcs, items)[0].type == M.MAV_MISSION_ACCEPTED
    ack = gcs.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, len(items))
    assert ack.result == M.MAV_RESULT_FAILED
    assert gcs.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 2).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 1.5).result == M.MAV_RESULT_DENIED
    # the message form: no ACK, MISSION_CURRENT echoes the seq sent (the periodic one says
    # 0 until the mission runs); seq 0 means item 1
    gcs.send(M.MAVLink_mission_set_current_message(1, 1, 3))
    assert gcs.wait("MISSION_CURRENT", timeout=5, pred=lambda m: m.seq == 3) is not None
    assert ap.vehicles[0].nav.current == 3
    gcs.send(M.MAVLink_mission_set_current_message(1, 1, 0))
    end = time.monotonic() + 5
    while ap.vehicles[0].nav.current != 1 and time.monotonic() < end:
        time.sleep(0.01)
    assert ap.vehicles[0].nav.current == 1


def test_a_vehicle_that_never_gets_ready_refuses_guided_and_arming(small: Scenario,
                                                                    gcs: Gcs) -> None:
    f = _fleet(small, gcs, speedup=50.0, ready_after_s=(math.inf, 0.0, 0.0))
    with f:
        assert gcs.wait("HEARTBEAT", timeout=10) is not None
        end = time.monotonic() + 10
        while f.t < 60.0 and time.monotonic() < end:  # a minute of simulated time
            time.sleep(0.05)
        assert _mode(gcs, GUIDED).result == M.MAV_RESULT_FAILED
        ack = gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_FAILED
        st = gcs.wait("SYS_STATUS", timeout=10)
        assert st is not None and not st.onboard_control_sensors_health & 32
    assert f.vehicles[1].ap.ready() and not f.vehicles[0].ap.ready()


def test_no_sensor_sends_no_observation(small: Scenario, gcs: Gcs) -> None:
    f = _fleet(small, gcs, sensor=False)
    with f:
        _start(gcs, build_mission(small, 1, PATH[:4], "ardupilot").items)
        assert gcs.wait("HEARTBEAT", timeout=60,
                        pred=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                        and f.vehicles[0].nav.complete)
    assert f.vehicles[0].stats.sensed_cells == PATH[:4]  # it flew over them ...
    assert not [m for m in gcs.log if m.get_type() == "TUNNEL"]  # ... and told nobody


def test_mixed_fleet_px4_and_ardupilot(small: Scenario, gcs: Gcs) -> None:
    n = len(small.fleet.uavs)
    f = Fleet(small, FleetOptions(speedup=5.0, local_ports=(0,) * n,
                                  remote_ports=(gcs.port,) * n, telemetry=False,
                                  autopilot=("px4", "ardupilot", "px4")))
    with f:
        seen: dict[int, int] = {}
        for _ in range(30):
            m = gcs.wait("HEARTBEAT", timeout=5)
            if m is not None:
                seen[m.get_srcSystem()] = m.autopilot
            if len(seen) == n:
                break
    assert seen == {1: M.MAV_AUTOPILOT_PX4, 2: M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    3: M.MAV_AUTOPILOT_PX4}


def _wpl(tmp_path: Path, small: Scenario) -> Path:
    p = tmp_path / "uav1.waypoints"
    build = build_mission(small, 1, PATH, "ardupilot")
    write_wpl(p, build.items, build.home, "ardupilot")
    return p


def test_upload_verify_passes_against_ardupilot_mode(small: Scenario, gcs: Gcs,
                                                      tmp_path: Path, capsys) -> None:
    wpl = _wpl(tmp_path, small)
    f = _fleet(small, gcs, ready_after_s=0.0)
    gcs.close()  # the CLI takes the vehicle's peer port instead
    url = f"udpin:127.0.0.1:{gcs.port}"
    with f:
        rc = main(["upload", str(wpl), "--connect", url, "--verify", "--timeout", "10"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "verified" in out.out


def test_upload_verify_fails_on_a_vehicle_storing_something_else(
        small: Scenario, gcs: Gcs, tmp_path: Path, capsys,
        monkeypatch: pytest.MonkeyPatch) -> None:
    real = ap_mission.stored_item

    def off_by_a_metre(item: MissionItem, autopilot: str) -> MissionItem:
        it = real(item, autopilot)
        return replace(it, z=it.z + 1.0) if it.command == M.MAV_CMD_NAV_WAYPOINT else it

    monkeypatch.setattr(ap_mission, "stored_item", off_by_a_metre)
    wpl = _wpl(tmp_path, small)
    f = _fleet(small, gcs, ready_after_s=0.0)
    gcs.close()
    url = f"udpin:127.0.0.1:{gcs.port}"
    with f:
        rc = main(["upload", str(wpl), "--connect", url, "--verify", "--timeout", "10"])
    err = capsys.readouterr().err
    assert rc == 2
    errors = [line for line in err.splitlines() if "error" in line]  # (progress bars aside)
    assert len(errors) == 1
    assert "--verify" in errors[0] and " z: sent 40, vehicle has 41" in errors[0]


@pytest.mark.parametrize("flag, value, words", [
    ("--autopilot", "apm", ["--autopilot apm", "'apm'"]),
    ("--autopilot", "px4,ardupilot", ["--autopilot px4,ardupilot", "2 entries for 3"]),
    ("--ready-after", "-1", ["--ready-after -1", "'-1'"]),
    ("--ready-after", "soon", ["--ready-after soon", "'soon'"]),
    ("--ready-after", "1,2", ["--ready-after 1,2", "2 entries for 3"]),
])
def test_bad_flag_value_is_one_line_exit_2(flag: str, value: str, words: list[str]) -> None:
    r = subprocess.run([sys.executable, "-m", "sitl", "small", flag, value,
                        "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), r.stderr


def test_local_api_loads_stored_form_and_flies(small: Scenario) -> None:
    n = len(small.fleet.uavs)
    f = Fleet(small, FleetOptions(speedup=1000.0, local_ports=(0,) * n, remote_ports=(9,) * n,
                                  telemetry=False, autopilot=("ardupilot",)))
    v = f.vehicles[0]
    items = build_mission(small, 1, PATH, "ardupilot").items
    plan = v.load_plan(items)
    assert list(plan.items) == stored_plan(items, "ardupilot")
    assert v.arm_and_start() and v.ap.custom_mode() == AUTO
    try:
        f.run(until=lambda fl: fl.vehicles[0].nav.complete and not fl.vehicles[0].nav.armed,
              max_sim_s=300.0)
    finally:
        f.close()
    assert v.stats.sensed_cells == PATH


def test_cli_flags_reach_the_fleet_options() -> None:
    from sitl.cli import build_parser, options_from_args

    args = build_parser().parse_args(["small", "--autopilot", "px4, ardupilot,px4",
                                      "--no-sensor", "--ready-after", "1,never,2.5"])
    opts = options_from_args(args, 3)
    assert opts.autopilot == ("px4", "ardupilot", "px4") and opts.sensor is False
    assert opts.ready_after_s == (1.0, math.inf, 2.5)
    opts = options_from_args(build_parser().parse_args(["small"]), 3)
    assert opts.autopilot == ("px4",) and opts.sensor is True


def _texts(gcs: Gcs, words: str) -> int:
    gcs.collect(0.3)
    return sum(words in m.text for m in gcs.log if m.get_type() == "STATUSTEXT")


def test_upload_during_take_off_finishes_it_without_a_restart(small: Scenario,
                                                              gcs: Gcs) -> None:
    f = _fleet(small, gcs, speedup=4.0, model="quad")  # a take-off that takes its time
    with f:
        _start(gcs, build_mission(small, 1, PATH, "ardupilot").items)  # 1 takeoff ...
        v = f.vehicles[0]
        end = time.monotonic() + 30
        while not (v.nav.current == 1 and v.nav.st.alt > 1.0) and time.monotonic() < end:
            time.sleep(0.01)
        new = build_mission(small, 1, [(0, 2), (2, 4)], "ardupilot", include_takeoff=False)
        assert new.items[2].command == M.MAV_CMD_NAV_WAYPOINT  # 2 wp (0, 2), 3 wp (2, 4)
        assert v.nav.st.alt < 25.0, "the take-off ended before the upload"
        assert _upload(gcs, new.items)[0].type == M.MAV_MISSION_ACCEPTED
        assert gcs.wait("MISSION_ITEM_REACHED", timeout=60, pred=lambda m: m.seq == 3)
        u, w = v.nav.st.x / small.grid.cell_size_m, v.nav.st.y / small.grid.cell_size_m
        # the take-off went on (no restart in TAKEOFF), then items 2, 3 of the new mission
        assert _texts(gcs, "Auto mission changed") == 0
        assert (int(u), int(w)) == (2, 4)


def test_legacy_mission_item_draws_one_warning_per_upload(ap: Fleet, gcs: Gcs,
                                                         small: Scenario) -> None:
    items = build_mission(small, 1, PATH, "ardupilot").items
    warning = "got MISSION_ITEM; GCS should send MISSION_ITEM_INT"
    _wait_ready(gcs)
    assert _upload(gcs, items)[0].type == M.MAV_MISSION_ACCEPTED   # MISSION_ITEM_INT
    assert _texts(gcs, warning) == 0
    for _ in range(2):
        gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0, 0))
        while (m := gcs.wait(("MISSION_REQUEST", "MISSION_ACK"), 10.0)).get_type() != \
                "MISSION_ACK":
            it = items[m.seq]
            gcs.send(M.MAVLink_mission_item_message(
                1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                it.param2, it.param3, it.param4, it.x * 1e-7, it.y * 1e-7, it.z, 0))
        assert m.type == M.MAV_MISSION_ACCEPTED
    assert _texts(gcs, warning) == 2                      # once in each legacy upload
    for seq in (0, 1, 2):
        gcs.send(M.MAVLink_mission_request_message(1, 1, seq, 0))
        assert gcs.wait("MISSION_ITEM", timeout=5, pred=lambda m, s=seq: m.seq == s)
    assert _texts(gcs, "got MISSION_REQUEST; use MISSION_REQUEST_INT!") == 1


def _param(gcs: Gcs, name: str, timeout: float = 3.0) -> Any:
    return gcs.wait("PARAM_VALUE", timeout,
                    pred=lambda m: m.param_id.split("\x00")[0] == name)


def test_parameters_answer_as_arducopter_does(ap: Fleet, gcs: Gcs, small: Scenario) -> None:
    gcs.wait("HEARTBEAT", timeout=10)
    gcs.send(M.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1))
    p = _param(gcs, "WPNAV_SPEED")
    assert p is not None and p.param_type == M.MAV_PARAM_TYPE_REAL32
    assert p.param_value == pytest.approx(small.fleet.uavs[0].speed_mps * 100.0)
    assert p.param_index == 65535                        # -1: asked by name
    # integers come cast to the float (not bytewise as PX4 sends them), typed as declared
    gcs.send(M.MAVLink_param_request_read_message(1, 1, b"SYSID_THISMAV", -1))
    p = _param(gcs, "SYSID_THISMAV")
    assert (p.param_value, p.param_type) == (1.0, M.MAV_PARAM_TYPE_INT16)
    gcs.send(M.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    assert gcs.wait("PARAM_VALUE", timeout=1.0) is None  # ArduPilot does not answer
    gcs.send(M.MAVLink_param_request_list_message(1, 1))
    listed = {}
    while (m := gcs.wait("PARAM_VALUE", timeout=2.0)) is not None:
        listed[m.param_index] = m.param_id.split("\x00")[0]
        if len(listed) == m.param_count:
            break
    assert sorted(listed) == list(range(len(listed)))
    assert {"WPNAV_SPEED", "WPNAV_RADIUS", "RTL_ALT", "ARMING_CHECK"} <= set(listed.values())
    gcs.send(M.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 500.0,
                                         M.MAV_PARAM_TYPE_REAL32))
    p = _param(gcs, "WPNAV_SPEED")
    assert (p.param_value, p.param_index) == (500.0, 65535)
    assert ap.vehicles[0].nav.cruise == pytest.approx(5.0)  # the simulated speed follows


def test_mis_total_counts_the_stored_mission(ap: Fleet, gcs: Gcs, small: Scenario) -> None:
    items = build_mission(small, 1, PATH, "ardupilot").items
    _wait_ready(gcs)
    assert _upload(gcs, items)[0].type == M.MAV_MISSION_ACCEPTED
    gcs.send(M.MAVLink_param_request_read_message(1, 1, b"MIS_TOTAL", -1))
    p = _param(gcs, "MIS_TOTAL")
    assert p is not None and p.param_value == len(items)
