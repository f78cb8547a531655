"""Autopilot adapters: which one a HEARTBEAT picks, and what "ready to arm" means."""

from __future__ import annotations

import pytest

from mavlink_bridge.dialect import mavlink
from mavplan.daemon.autopilots import ArduPilotAdapter, Px4Adapter, adapter_for
from mavplan.daemon.vehicle import VehicleState

PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


def _state(**kw: object) -> VehicleState:
    st = VehicleState(last_heartbeat=1.0)
    for k, v in kw.items():
        setattr(st, k, v)
    return st


def test_auto_follows_the_heartbeat() -> None:
    ap = adapter_for("auto", _state(autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                    mav_type=mavlink.MAV_TYPE_QUADROTOR))
    assert isinstance(ap, ArduPilotAdapter) and ap.flavour == "ardupilot" and not ap.plane
    assert isinstance(adapter_for("auto", _state(autopilot=mavlink.MAV_AUTOPILOT_PX4)),
                      Px4Adapter)
    plane = adapter_for("auto", _state(autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                       mav_type=mavlink.MAV_TYPE_FIXED_WING))
    assert isinstance(plane, ArduPilotAdapter) and plane.plane


def test_a_forced_choice_wins_over_the_heartbeat() -> None:
    st = _state(autopilot=mavlink.MAV_AUTOPILOT_PX4)
    assert adapter_for("ardupilot", st).flavour == "ardupilot"
    with pytest.raises(ValueError, match="autopilot"):
        adapter_for("betaflight", st)


def test_not_ready_while_prearm_checks_fail() -> None:
    st = _state(sensors_present=PREARM, sensors_health=0, status_text="PreArm: GPS: No Fix")
    reason = Px4Adapter().not_ready(st)
    assert reason is not None and "pre-arm" in reason and "No Fix" in reason


def test_not_ready_without_a_3d_fix() -> None:
    st = _state(sensors_present=PREARM, sensors_health=PREARM, gps_fix=2)
    assert "GPS" in (ArduPilotAdapter().not_ready(st) or "")


def test_ready_with_healthy_checks_and_a_fix() -> None:
    st = _state(sensors_present=PREARM, sensors_health=PREARM,
                gps_fix=mavlink.GPS_FIX_TYPE_3D_FIX)
    assert ArduPilotAdapter().not_ready(st) is None
    assert Px4Adapter().not_ready(_state()) is None   # reports neither: nothing to wait for


def test_arrived_when_complete_or_disarmed_after_flying() -> None:
    ap = ArduPilotAdapter()
    assert ap.arrived(_state(mission_state=mavlink.MISSION_STATE_COMPLETE))
    assert ap.arrived(_state(was_armed=True, armed=False))
    assert not ap.arrived(_state(was_armed=True, armed=True))
    assert not ap.arrived(_state())


class _RecordingLink:
    """Stands in for VehicleLink: records the SET_MESSAGE_INTERVAL requests."""

    def __init__(self) -> None:
        self.requests: list[tuple[int, int]] = []

    def set_message_interval(self, msg_id: int, interval_us: int) -> bool:
        self.requests.append((msg_id, interval_us))
        return True


def test_ardupilot_asks_for_the_status_streams_it_does_not_send_unasked() -> None:
    link = _RecordingLink()
    ArduPilotAdapter().request_telemetry(link)  # type: ignore[arg-type]
    asked = dict(link.requests)
    assert set(asked) == {mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
                          mavlink.MAVLINK_MSG_ID_MISSION_CURRENT}
    assert all(0 < us <= 1_000_000 for us in asked.values())


def test_px4_asks_for_no_extra_streams() -> None:
    link = _RecordingLink()
    Px4Adapter().request_telemetry(link)  # type: ignore[arg-type]
    assert link.requests == []
