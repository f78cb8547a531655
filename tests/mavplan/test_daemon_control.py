"""Parametric control of one agent (mavplan.daemon.control), with a stand-in ground
component."""

from __future__ import annotations

import struct
from typing import Any

from mavlink_bridge import planner_share
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.params import INT32, REAL32
from mavplan.daemon.control import ChangeEffect, PlannerControl, status_line
from mission_planner.scenario import PlannerConfig


class FakeComponent:
    def __init__(self, system_id: int = 3) -> None:
        self.system_id = system_id
        self.inbox: list[Any] = []
        self.sent: list[tuple[str, tuple[Any, ...]]] = []
        self.texts: list[str] = []

    def set_system_id(self, s: int) -> None:
        self.system_id = s

    def poll(self) -> list[Any]:
        out, self.inbox = self.inbox, []
        return out

    def send(self, fn: str, *args: Any) -> None:
        self.sent.append((fn, args))

    def statustext(self, text: str, severity: int = 6) -> None:
        self.texts.append(text)


def _set(name: str, value: float, ptype: int = REAL32) -> Any:
    return mavlink.MAVLink(None, 245, 190).param_set_encode(3, 191, name.encode(), value, ptype)


def _control() -> tuple[PlannerControl, FakeComponent]:
    comp = FakeComponent()
    return PlannerControl(3, 3, PlannerConfig(w=0.5), comp), comp  # type: ignore[arg-type]


def test_fleet_scoped_set_is_a_change_and_a_share():
    ctl, comp = _control()
    comp.inbox.append(_set("MP_W", 0.2))
    changes, shares = ctl.poll()
    assert [c.after for c in changes] == [PlannerConfig(w=0.2)]
    assert changes[0].description == "w 0.5 -> 0.2" and changes[0].fleet
    assert [s.key for s in shares] == [(1, 3)]
    assert [fn for fn, _ in comp.sent] == ["param_value_send"]


def test_vehicle_scoped_set_is_not_shared():
    ctl, comp = _control()
    comp.inbox += [_set("MP_SCOPE", 0.0, INT32), _set("MP_W", 0.0)]
    changes, shares = ctl.poll()
    assert len(changes) == 1 and not changes[0].fleet and shares == []


def test_unknown_name_is_answered_with_a_text_naming_the_uav():
    ctl, comp = _control()
    comp.inbox.append(_set("MP_NOPE", 1.0))
    assert ctl.poll() == ([], [])
    assert comp.texts == ["UAV 3: unknown param: MP_NOPE"]


def test_a_peer_share_is_adopted_once_and_broadcast():
    ctl, comp = _control()
    payload = planner_share.encode(planner_share.SharedSettings(4, 1, PlannerConfig(bound=1.3)))
    ch = ctl.on_shared(payload)
    assert ch is not None and ch.after.bound == 1.3 and ch.source == "fleet from agent 1"
    assert {a[0] for _, a in comp.sent} == {b"MP_W", b"MP_BOUND"}
    assert ctl.on_shared(payload) is None


def test_ardupilot_vehicle_gets_int32_as_a_cast():
    ctl, comp = _control()
    ctl.attach_vehicle(7, "ardupilot")
    comp.inbox.append(mavlink.MAVLink(None, 245, 190).param_request_read_encode(
        7, 191, b"MP_SCOPE", -1))
    ctl.poll()
    (_, (name, value, ptype, _count, _index)), = comp.sent
    assert (name, value, ptype, comp.system_id) == (b"MP_SCOPE", 1.0, INT32, 7)
    ctl.attach_vehicle(7, "px4")
    comp.sent.clear()
    comp.inbox.append(mavlink.MAVLink(None, 245, 190).param_request_read_encode(
        7, 191, b"MP_SCOPE", -1))
    ctl.poll()
    assert struct.pack("<f", comp.sent[0][1][1]) == struct.pack("<i", 1)


def test_status_line_says_what_changed_and_its_effect():
    ctl, comp = _control()
    comp.inbox.append(_set("MP_W", 0.2))
    (ch,), _ = ctl.poll()
    assert status_line(3, ch, ChangeEffect(41.34, 44.6, 1.713, 0.93)) == (
        "UAV 3: w 0.5 -> 0.2, path 41.3 -> 44.6 cells, danger 1.71 -> 0.93")


def test_restore_takes_the_recorded_settings_into_the_parameters():
    ctl, comp = _control()
    comp.inbox.append(_set("MP_BOUND", 1.4))
    ctl.poll()
    back, _ = _control()
    back.restore(ctl.record())
    assert back.config == ctl.config and back.config.bound == 1.4
    assert back.params.server.get("MP_W") == -1.0
    assert back.fleet.key == (1, 3)


def test_scope_change_is_flagged_for_the_state_log_and_restored():
    ctl, comp = _control()
    comp.inbox.append(_set("MP_SCOPE", 0.0, INT32))
    assert ctl.poll() == ([], []) and ctl.scope_changed
    back, _ = _control()
    back.restore(ctl.record())
    assert back.params.scope == 0


def test_follow_takes_settings_changed_elsewhere_and_a_later_set_builds_on_them():
    ctl, comp = _control()
    ctl.follow(PlannerConfig(w=0.5, criterion="distance", bound=1.2))
    assert ctl.params.server.get("MP_W") == -1.0 and ctl.params.server.get("MP_CRIT") == 1
    assert {a[0] for _, a in comp.sent} == {b"MP_W", b"MP_BOUND", b"MP_CRIT"}
    comp.inbox.append(_set("MP_BOUND", 1.5))
    (ch,), _ = ctl.poll()
    assert ch.after.criterion == "distance" and ch.after.bound == 1.5
