"""The vehicle side of the mission protocol as ArduPilot (4.x) behaves.

What differs from PX4's (sitl/mission_server.py), after ArduPilot's GCS_MAVLink
MissionItemProtocol and AP_Mission:

- items are requested with MISSION_REQUEST (id 40), never MISSION_REQUEST_INT; the
  request is re-sent after 1 s without an item, and the upload is cancelled
  (MISSION_ACK OPERATION_CANCELLED, "Mission upload timeout") after 8 s;
- right after boot, while AP_Mission is not initialised (the boot phase; modelled as lasting
  until GPS and EKF are ready), MISSION_COUNT is answered NO_SPACE, "Only 0 items are
  supported";
- more than 650 items (home included) is NO_SPACE;
- mission storage is not atomic: MISSION_COUNT truncates the stored mission, every
  accepted item is written at once, and a refused item ends the upload leaving what was
  written (a fence upload is buffered and stored only when complete);
- an item out of sequence is answered MISSION_ACK INVALID_SEQUENCE and the upload goes on;
  a MISSION_COUNT from the same sender restarts the upload, from another one is DENIED;
- what is stored is the command in ArduPilot's packed form
  (mission_planner/autopilot_storage.py): downloads return that, with seq 0 the vehicle's
  home, `autocontinue` 1 and `current` marking the item being flown;
- downloads are stateless: any seq may be asked with MISSION_REQUEST_INT (answered
  MISSION_ITEM_INT) or MISSION_REQUEST (answered with the legacy MISSION_ITEM);
- MISSION_SET_CURRENT jumps to an item (seq 0 means the first real item, 1) and echoes
  MISSION_CURRENT with the seq sent;
- a download marks `current` on the item whose command id equals the current index
  (ArduPilot 4.5 compares the wrong field; do not rely on it);
- STATUSTEXT (WARNING) "got MISSION_ITEM; GCS should send MISSION_ITEM_INT" the first
  time a legacy MISSION_ITEM comes, and "got MISSION_REQUEST; use MISSION_REQUEST_INT!" the
  first time a download asks with MISSION_REQUEST; both once per mission type until the
  next upload starts (MissionItemProtocol's warning flags; MISSION_ITEM_INT draws none);
- the opaque id of MISSION_ACK and MISSION_COUNT is a CRC32 of the stored items from seq 1
  (frame, command, autocontinue, params, x, y, z), never 0 for a non-empty mission.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from mavlink_bridge.dialect import mavlink
from mission_planner.autopilot_storage import ardupilot_check, stored_item
from mission_planner.mission_items import MissionItem
from sitl.mission_server import FENCE, MISSION, RALLY, Plan
from sitl.wire import crc32part

log = logging.getLogger(__name__)
__all__ = ["ArduPilotMissionServer", "mission_crc"]

M = mavlink

CAPACITY = {MISSION: 650, FENCE: 100, RALLY: 10}
RETRY_S = 1.0
TIMEOUT_S = 8.0


@dataclass
class ApMissionStats:
    uploads_accepted: int = 0
    uploads_rejected: int = 0
    no_space: int = 0
    out_of_sequence: int = 0
    timeouts: int = 0
    requests_resent: int = 0
    downloads: int = 0
    legacy_requests: int = 0
    stray: int = 0
    wrong_target: int = 0


@dataclass
class _Upload:
    partner: tuple[int, int]
    mission_type: int
    count: int
    next_seq: int = 0
    last_recv: float = 0.0
    last_sent: float = 0.0
    written: list[MissionItem] = field(default_factory=list)


def mission_crc(items: tuple[MissionItem, ...]) -> int:
    """ArduPilot's opaque id: CRC32 of the stored items from seq 1 (0 -> UINT32_MAX)."""
    crc = 0
    for it in items[1:]:
        crc = crc32part(struct.pack("<BHB4fiif", it.frame, it.command, it.autocontinue,
                                    it.param1, it.param2, it.param3, it.param4, it.x, it.y,
                                    it.z), crc)
    return crc or (0xFFFFFFFF if len(items) > 1 else 0)


class ArduPilotMissionServer:
    """ArduPilot-faithful mission storage and transfer of one vehicle (module docstring)."""

    def __init__(self, sysid: int, compid: int, send: Callable[[Any], None], *,
                 ready: Callable[[], bool], home: Callable[[], MissionItem],
                 on_plan: Callable[[Plan, int], None],
                 get_current: Callable[[], int],
                 on_set_current: Callable[[int], bool],
                 can_clear: Callable[[], bool],
                 statustext: Callable[[str, int], None],
                 retry_s: float = RETRY_S, timeout_s: float = TIMEOUT_S) -> None:
        self.sysid, self.compid = sysid, compid
        self._send = send
        self._ready = ready
        self._home = home
        self._on_plan = on_plan
        self._get_current = get_current
        self._set_current = on_set_current
        self._can_clear = can_clear
        self._text = statustext
        self.retry_s, self.timeout_s = retry_s, timeout_s
        self.capacity = dict(CAPACITY)
        self.plans: dict[int, Plan] = {t: Plan(t) for t in (MISSION, FENCE, RALLY)}
        self._up: _Upload | None = None
        # mission types warned about a legacy MISSION_ITEM / MISSION_REQUEST since their
        # last upload started
        self._warned_item: set[int] = set()
        self._warned_request: set[int] = set()
        self.stats = ApMissionStats()

    @property
    def busy(self) -> bool:
        return self._up is not None

    def handle(self, msg: Any, now: float) -> bool:
        """Handle one mission-protocol message; False if it is not one."""
        handler = self._HANDLERS.get(msg.get_msgId())
        if handler is None:
            return False
        if msg.target_system != self.sysid:
            self.stats.wrong_target += 1
            return True
        handler(self, msg, now)
        return True

    def tick(self, now: float) -> None:
        up = self._up
        if up is None:
            return
        if now - up.last_recv > self.timeout_s:
            self.stats.timeouts += 1
            self._up = None
            self._text("Mission upload timeout", 4)
            self._ack(up.partner, M.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            self._written(up)
            return
        if now - up.last_sent > self.retry_s:
            self.stats.requests_resent += 1
            self._request(up, now)

    # ------------------------------------------------------------------ helpers
    def _ack(self, partner: tuple[int, int], result: int, mtype: int) -> None:
        self._send(M.MAVLink_mission_ack_message(partner[0], partner[1], result, mtype,
                                                 self.plans[mtype].crc if mtype in self.plans
                                                 else 0))

    def _request(self, up: _Upload, now: float) -> None:
        up.last_sent = now
        self._send(M.MAVLink_mission_request_message(up.partner[0], up.partner[1],
                                                     up.next_seq, up.mission_type))

    def _store(self, mtype: int, items: list[MissionItem]) -> Plan:
        items = [replace(it, seq=k) for k, it in enumerate(items)]
        plan = Plan(mtype, tuple(items), mission_crc(tuple(items)) if mtype == MISSION else 0)
        self.plans[mtype] = plan
        return plan

    def _written(self, up: _Upload, complete: bool = False) -> None:
        """What the upload left in storage goes to the vehicle: the mission is written in
        place (a failed upload leaves a mix), a fence only once complete."""
        if up.mission_type != MISSION and not complete:
            return
        plan = self._store(up.mission_type, up.written)
        self._on_plan(plan, 0)

    # ------------------------------------------------------------------ upload
    def _on_count(self, msg: Any, now: float) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if mtype not in self.plans:
            self._ack(partner, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self._up is not None and self._up.partner != partner:
            self._ack(partner, M.MAV_MISSION_DENIED, mtype)
            return
        self._up = None  # the same sender restarts
        capacity = self.capacity[mtype] if mtype != MISSION or self._ready() else 0
        if msg.count > capacity:  # AP_Mission not initialised yet: room for 0 items
            self.stats.no_space += 1
            self._text(f"Only {capacity} items are supported", 4)
            self._ack(partner, M.MAV_MISSION_NO_SPACE, mtype)
            return
        # the mission is truncated at once and written in place; a fence is buffered
        stored = list(self.plans[mtype].items[:msg.count]) if mtype == MISSION else []
        up = _Upload(partner, mtype, int(msg.count), last_recv=now, written=stored)
        if msg.count == 0:
            if mtype == MISSION and not self._can_clear():
                self._ack(partner, M.MAV_MISSION_ERROR, mtype)
                return
            self._written(up, complete=True)
            self._ack(partner, M.MAV_MISSION_ACCEPTED, mtype)
            return
        self._up = up
        self._warned_item.discard(mtype)
        self._warned_request.discard(mtype)
        self._request(up, now)

    def _on_item(self, msg: Any, now: float) -> None:
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if (msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM and mtype in self.plans
                and mtype not in self._warned_item):
            self._warned_item.add(mtype)  # before any other check, as ArduPilot does
            self._text("got MISSION_ITEM; GCS should send MISSION_ITEM_INT", 4)
        up = self._up
        if up is None:
            self.stats.stray += 1
            return
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.seq != up.next_seq:
            self.stats.out_of_sequence += 1
            self._ack(partner, M.MAV_MISSION_INVALID_SEQUENCE, up.mission_type)
            return
        if partner != up.partner:
            self._ack(partner, M.MAV_MISSION_DENIED, up.mission_type)
            return
        item = _to_item(msg, msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM_INT)
        result = ardupilot_check(item) if up.mission_type == MISSION else 0
        if result:
            self.stats.uploads_rejected += 1
            self._up = None
            self._ack(partner, result, up.mission_type)
            self._written(up)
            return
        if up.mission_type == MISSION:
            item = stored_item(item, "ardupilot")
        if item.seq < len(up.written):
            up.written[item.seq] = item
        else:
            up.written.append(item)
        up.last_recv = now
        up.next_seq += 1
        if up.next_seq < up.count:
            self._request(up, now)
            return
        self._up = None
        self.stats.uploads_accepted += 1
        self._text("Flight plan received", 6)
        self._written(up, complete=True)
        self._ack(partner, M.MAV_MISSION_ACCEPTED, up.mission_type)

    # ------------------------------------------------------------------ download
    def _on_request_list(self, msg: Any, now: float) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if mtype not in self.plans:
            self._ack(partner, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self._up is not None:
            self._ack(partner, M.MAV_MISSION_DENIED, mtype)
            return
        self.stats.downloads += 1
        plan = self.plans[mtype]
        self._send(M.MAVLink_mission_count_message(partner[0], partner[1], self._count(mtype),
                                                   mtype, plan.crc))

    def _count(self, mtype: int) -> int:
        n = self.plans[mtype].count
        return max(n, 1) if mtype == MISSION else n  # home is always there

    def _on_request(self, msg: Any, now: float) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        legacy = msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_REQUEST
        if mtype not in self.plans:
            self._ack(partner, M.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self._up is not None:
            self._ack(partner, M.MAV_MISSION_DENIED, mtype)
            return
        seq = int(msg.seq)
        if seq != 0 and seq >= self._count(mtype) or (seq == 0 and mtype != MISSION
                                                      and not self._count(mtype)):
            self._send(M.MAVLink_mission_count_message(partner[0], partner[1],
                                                       self._count(mtype), mtype,
                                                       self.plans[mtype].crc))
            self._ack(partner, M.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = self._home() if mtype == MISSION and seq == 0 else self.plans[mtype].items[seq]
        # ArduPilot marks the item whose command id equals the current index (sic)
        current = 1 if (mtype == MISSION and it.command == self._get_current()) else 0
        if legacy:
            self.stats.legacy_requests += 1
            if mtype not in self._warned_request:
                self._warned_request.add(mtype)
                self._text("got MISSION_REQUEST; use MISSION_REQUEST_INT!", 4)
            self._send(M.MAVLink_mission_item_message(
                partner[0], partner[1], seq, it.frame, it.command, current, 1, it.param1,
                it.param2, it.param3, it.param4, it.x * 1e-7, it.y * 1e-7, it.z, mtype))
            return
        self._send(M.MAVLink_mission_item_int_message(
            partner[0], partner[1], seq, it.frame, it.command, current, 1, it.param1,
            it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype))

    # ------------------------------------------------------------------ clear / current
    def _on_clear_all(self, msg: Any, now: float) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if self._up is not None and self._up.partner != partner:
            self._ack(partner, M.MAV_MISSION_ERROR, mtype)
            return
        self._up = None
        types = (MISSION, FENCE, RALLY) if mtype == M.MAV_MISSION_TYPE_ALL else (mtype,)
        if any(t not in self.plans for t in types) or (MISSION in types
                                                       and not self._can_clear()):
            self._ack(partner, M.MAV_MISSION_ERROR, mtype)
            return
        for t in types:
            self._on_plan(self._store(t, []), 0)
        self._ack(partner, M.MAV_MISSION_ACCEPTED, mtype)

    def _on_set_current(self, msg: Any, now: float) -> None:
        self._set_current(int(msg.seq))

    def _on_gcs_ack(self, msg: Any, now: float) -> None:
        pass  # ArduPilot ignores MISSION_ACK from a GCS

    _HANDLERS: dict[int, Callable[[ArduPilotMissionServer, Any, float], None]] = {
        M.MAVLINK_MSG_ID_MISSION_COUNT: _on_count,
        M.MAVLINK_MSG_ID_MISSION_ITEM_INT: _on_item,
        M.MAVLINK_MSG_ID_MISSION_ITEM: _on_item,
        M.MAVLINK_MSG_ID_MISSION_ACK: _on_gcs_ack,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: _on_request_list,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: _on_request,
        M.MAVLINK_MSG_ID_MISSION_REQUEST: _on_request,
        M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: _on_clear_all,
        M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: _on_set_current,
    }


def _to_item(msg: Any, is_int: bool) -> MissionItem:
    x, y = msg.x, msg.y
    if not is_int:  # legacy MISSION_ITEM: degrees as float (ArduPilot multiplies by 1e7)
        x = int(x * 1e7) if math.isfinite(x) and abs(x) <= 90 else 1_000_000_000
        y = int(y * 1e7) if math.isfinite(y) and abs(y) <= 180 else 2_000_000_000
    return MissionItem(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                       autocontinue=msg.autocontinue, param1=float(msg.param1),
                       param2=float(msg.param2), param3=float(msg.param3),
                       param4=float(msg.param4), x=int(x), y=int(y), z=float(msg.z),
                       mission_type=int(getattr(msg, "mission_type", 0) or 0))
