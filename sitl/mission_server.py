"""The vehicle side of the MAVLink mission protocol, as PX4's mavlink_mission.cpp behaves.

Pure protocol logic, no sockets: messages come in through `handle(msg, now)`, replies go
out through the `send` callback, and `tick(now)` drives the timers. Behaviour copied from
PX4 (docs/protocol.md#px4-vehicle-side, docs/missions.md#frames, docs/missions.md#geofence):

- address check (target_system == own, target_component in {own, 190, 0});
- one transfer at a time; a MISSION_COUNT while busy is answered MISSION_ACK(ERROR), except
  a repeat from the same partner still waiting for item 0 (re-requests item 0);
- the pending request is re-sent with no cap, at most every `retry_s` (250 ms, PX4's
  fixed period); the transfer is abandoned after `timeout_s` (5 s) without any message
  from the partner;
- out-of-order items are dropped silently (the retry re-requests the expected seq);
- a GCS's MISSION_ACK ends a download only if it is of the download's plan type, and an
  upload only if it is OPERATION_CANCELLED (UNSUPPORTED toggles INT mode, anything else
  is ignored); a download request of another plan type is ignored, an uploaded item of
  another plan type is answered ERROR and the upload goes on;
- exactly one final ACK, carrying opaque_id = PX4's running CRC32 of the items; a
  duplicate last item after completion is re-ACKed with the same opaque_id;
- the active plan is swapped only when the upload is complete; an upload whose CRC equals
  the active mission's does not replace it (the current item is kept);
- mission, fence and rally plans are stored apart; FENCE/RALLY items in a mission plan and
  fence polygons with fewer than 3 vertices are refused with ERROR;
- frame/command acceptance as PX4: positional commands in frames 0/3 (5/6 in INT mode),
  others only in frame 2, anything else UNSUPPORTED_FRAME / UNSUPPORTED; positions off the
  globe or non-finite altitudes are INVALID_PARAM5_X / 6_Y / 7.

Deliberate deviations, to follow the spec where PX4 does not: MISSION_REQUEST (legacy) is
answered with MISSION_ITEM_INT; downloads return the items exactly as uploaded (PX4
re-formats them, e.g. frame 3 comes back as 6), so verify-by-download compares exactly.
With `adaptive_retry` (the default) the re-request period adapts to the measured round
trip (mavlink_bridge.rtt: RTO = SRTT + 4 RTTVAR from request to item, Karn's rule, floor
`retry_floor_s`, PX4's `retry_s` as the ceiling), so a lost request on a fast link costs a
few round trips instead of 250 ms; it is never slower than PX4 (docs/protocol.md,
"Transfer timing"). `adaptive_retry=False` is PX4's fixed timer.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge.dialect import mavlink
from mavlink_bridge.rtt import RttEstimator
from mission_planner import mav_cmd as C
from mission_planner.mission_items import MissionItem
from sitl.wire import crc32part, item_crc_bytes

log = logging.getLogger(__name__)

MAV_COMP_ID_MISSIONPLANNER = mavlink.MAV_COMP_ID_MISSIONPLANNER
UINT16_MAX = 0xFFFF

# MAV_MISSION_RESULT
ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
ERROR = mavlink.MAV_MISSION_ERROR
UNSUPPORTED_FRAME = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
UNSUPPORTED = mavlink.MAV_MISSION_UNSUPPORTED
NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
INVALID_PARAM5_X = mavlink.MAV_MISSION_INVALID_PARAM5_X
INVALID_PARAM6_Y = mavlink.MAV_MISSION_INVALID_PARAM6_Y
INVALID_PARAM7 = mavlink.MAV_MISSION_INVALID_PARAM7
INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
OPERATION_CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED

MISSION, FENCE, RALLY, ALL = (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE,
                              mavlink.MAV_MISSION_TYPE_RALLY, mavlink.MAV_MISSION_TYPE_ALL)

# PX4 parse_mavlink_mission_item: commands with a position (frames 0/3/5/6), fence items,
# rally points
POSITION_COMMANDS = frozenset({
    C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TIME,
    C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_NAV_LOITER_TO_ALT,
    C.MAV_CMD_NAV_VTOL_TAKEOFF, C.MAV_CMD_NAV_VTOL_LAND, C.MAV_CMD_DO_SET_ROI_LOCATION,
    C.MAV_CMD_NAV_FENCE_RETURN_POINT, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, C.MAV_CMD_NAV_RALLY_POINT,
})
# ... and commands without one (frame 2 only)
MISSION_FRAME_COMMANDS = frozenset({
    C.MAV_CMD_NAV_RETURN_TO_LAUNCH, C.MAV_CMD_NAV_DELAY, C.MAV_CMD_CONDITION_DELAY,
    C.MAV_CMD_DO_JUMP, C.MAV_CMD_DO_CHANGE_SPEED, C.MAV_CMD_DO_SET_HOME, C.MAV_CMD_DO_SET_SERVO,
    C.MAV_CMD_DO_LAND_START, C.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, C.MAV_CMD_DO_SET_ROI_NONE,
    C.MAV_CMD_DO_SET_ROI, C.MAV_CMD_DO_DIGICAM_CONTROL, C.MAV_CMD_DO_MOUNT_CONFIGURE,
    C.MAV_CMD_DO_MOUNT_CONTROL, C.MAV_CMD_DO_SET_CAM_TRIGG_DIST, C.MAV_CMD_DO_GRIPPER,
    C.MAV_CMD_DO_AUTOTUNE_ENABLE, C.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, C.MAV_CMD_OBLIQUE_SURVEY,
    C.MAV_CMD_SET_CAMERA_MODE, C.MAV_CMD_SET_CAMERA_ZOOM, C.MAV_CMD_SET_CAMERA_FOCUS,
    C.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, C.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    C.MAV_CMD_IMAGE_START_CAPTURE, C.MAV_CMD_IMAGE_STOP_CAPTURE, C.MAV_CMD_DO_TRIGGER_CONTROL,
    C.MAV_CMD_VIDEO_START_CAPTURE, C.MAV_CMD_VIDEO_STOP_CAPTURE, C.MAV_CMD_DO_VTOL_TRANSITION,
    C.MAV_CMD_DO_WINCH,
})
FENCE_OR_RALLY = frozenset({
    C.MAV_CMD_NAV_FENCE_RETURN_POINT, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, C.MAV_CMD_NAV_RALLY_POINT,
})
GLOBAL_FRAMES_FLOAT = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT})
GLOBAL_FRAMES_INT = GLOBAL_FRAMES_FLOAT | {mavlink.MAV_FRAME_GLOBAL_INT,
                                         mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}

MAX_ALT_M = 100_000.0
DEFAULT_CAPACITY = {MISSION: 2000, FENCE: 500, RALLY: 50}


@dataclass(frozen=True)
class Plan:
    """One stored plan: its items (as uploaded) and PX4's CRC32 of them (0 when empty)."""

    mission_type: int
    items: tuple[MissionItem, ...] = ()
    crc: int = 0

    @property
    def count(self) -> int:
        return len(self.items)


@dataclass
class MissionServerStats:
    wrong_target: int = 0
    out_of_order_items: int = 0
    busy_rejections: int = 0
    timeouts: int = 0
    requests_resent: int = 0
    uploads_accepted: int = 0
    uploads_rejected: int = 0
    downloads: int = 0
    stray: int = 0


@dataclass
class _Transfer:
    kind: str  # "upload" | "download"
    partner: tuple[int, int]
    mission_type: int
    count: int
    next_seq: int = 0
    items: list[MissionItem] = field(default_factory=list)
    crc: int = 0
    current_seq: int = -1
    last_recv: float = 0.0
    last_sent: float = 0.0
    first_sent: float = 0.0
    """When the pending request was first sent (its answer's round trip starts here)."""
    resent: bool = False
    """The pending request was re-sent: its answer gives no round-trip sample (Karn)."""


def validate_item(item: MissionItem, int_mode: bool) -> int:
    """PX4's frame/command acceptance (docs/missions.md#frames): a MAV_MISSION_RESULT."""
    frames = GLOBAL_FRAMES_INT if int_mode else GLOBAL_FRAMES_FLOAT
    if item.frame in frames:
        if item.command not in POSITION_COMMANDS:
            return UNSUPPORTED
        # a position must be a position (PX4 would store nonsense; we refuse it)
        if not -900_000_000 <= item.x <= 900_000_000:
            return INVALID_PARAM5_X
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return INVALID_PARAM6_Y
        if not (math.isfinite(item.z) and abs(item.z) <= MAX_ALT_M):
            return INVALID_PARAM7
        return ACCEPTED
    if item.frame == 2:
        return ACCEPTED if item.command in MISSION_FRAME_COMMANDS else UNSUPPORTED
    return UNSUPPORTED_FRAME


class MissionServer:
    """PX4-faithful mission manager of one vehicle (see the module docstring)."""

    def __init__(self, sysid: int, compid: int, send: Callable[[Any], None], *,
                 retry_s: float = 0.25, timeout_s: float = 5.0,
                 adaptive_retry: bool = True, retry_floor_s: float = 0.02,
                 capacity: dict[int, int] | None = None,
                 on_plan: Callable[[Plan, int], None] | None = None,
                 get_current: Callable[[], int] | None = None,
                 on_set_current: Callable[[int], bool] | None = None,
                 statustext: Callable[[str, int], None] | None = None) -> None:
        self.sysid = sysid
        self.compid = compid
        self._send = send
        self.retry_s = retry_s
        self.timeout_s = timeout_s
        self.adaptive_retry = adaptive_retry
        # the round trip request -> item, kept across transfers (the link stays the same)
        self.rtt = RttEstimator(initial=retry_s, floor=min(retry_floor_s, retry_s),
                                ceiling=retry_s)
        self.capacity = dict(DEFAULT_CAPACITY if capacity is None else capacity)
        self.plans: dict[int, Plan] = {t: Plan(t) for t in (MISSION, FENCE, RALLY)}
        self._on_plan = on_plan
        self._get_current = get_current
        self._set_current_cb = on_set_current
        self._statustext = statustext
        self._xfer: _Transfer | None = None
        self._int_mode = True
        self._last_upload: tuple[tuple[int, int], int, int, int] | None = None
        self.stats = MissionServerStats()

    # ------------------------------------------------------------------ helpers
    @property
    def busy(self) -> bool:
        return self._xfer is not None

    def _text(self, text: str, severity: int = 4) -> None:
        log.info("sys %d: %s", self.sysid, text)
        if self._statustext is not None:
            self._statustext(text, severity)

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int,
             opaque_id: int = 0) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(
            partner[0], partner[1], result, mission_type, opaque_id))

    def _request(self, x: _Transfer, now: float, fresh: bool = True) -> None:
        x.last_sent = now
        if fresh:
            x.first_sent, x.resent = now, False
        else:
            x.resent = True
        cls = (mavlink.MAVLink_mission_request_int_message if self._int_mode
               else mavlink.MAVLink_mission_request_message)
        self._send(cls(x.partner[0], x.partner[1], x.next_seq, x.mission_type))

    def addressed(self, msg: Any) -> bool:
        ok = (msg.target_system == self.sysid
              and msg.target_component in (self.compid, MAV_COMP_ID_MISSIONPLANNER, 0))
        if not ok:
            self.stats.wrong_target += 1
        return bool(ok)

    def current_seq(self) -> int:
        return self._get_current() if self._get_current is not None else 0

    # ------------------------------------------------------------------ dispatch
    def handle(self, msg: Any, now: float) -> bool:
        """Handle one mission-protocol message; False if it is not one."""
        mid = msg.get_msgId()
        handler = self._HANDLERS.get(mid)
        if handler is None:
            return False
        if not self.addressed(msg):
            return True
        handler(self, msg, now)
        return True

    @property
    def retry_period(self) -> float:
        """Seconds before the pending request is sent again (retry_s unless adaptive)."""
        return self.rtt.rto if self.adaptive_retry else self.retry_s

    def tick(self, now: float) -> None:
        """Timers: re-request after retry_period; give up after timeout_s of silence."""
        x = self._xfer
        if x is None:
            return
        if now - x.last_recv > self.timeout_s:
            self.stats.timeouts += 1
            self._text("Operation timeout")
            self._xfer = None
            return
        if x.kind == "upload" and now - x.last_sent >= self.retry_period:
            self.stats.requests_resent += 1
            self.rtt.timed_out()
            self._request(x, now, fresh=False)

    # ------------------------------------------------------------------ upload
    def _on_count(self, msg: Any, now: float) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        x = self._xfer
        if x is not None:
            # a repeated MISSION_COUNT before item 0: restart with the new count
            if (x.kind == "upload" and x.partner == partner and x.next_seq == 0
                    and mtype in self.capacity and 0 < msg.count <= self.capacity[mtype]):
                x.count, x.mission_type, x.last_recv = msg.count, mtype, now
                self._request(x, now, fresh=False)
                return
            self.stats.busy_rejections += 1
            self._text("IGN MISSION_COUNT: Busy" if x.kind == "download"
                       else "WPM: REJ. CMD: Busy")
            self._ack(partner, ERROR, mtype)
            return
        if mtype not in self.capacity:
            self._ack(partner, ERROR, mtype)
            return
        if msg.count > self.capacity[mtype]:
            self.stats.uploads_rejected += 1
            self._ack(partner, NO_SPACE, mtype)
            return
        if msg.count == 0:
            self._store(Plan(mtype), 0)
            self._ack(partner, ACCEPTED, mtype, 0)
            return
        x = _Transfer("upload", partner, mtype, int(msg.count), last_recv=now)
        self._xfer = x
        self._request(x, now)

    def _on_item(self, msg: Any, now: float) -> None:
        is_int = msg.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT
        self._int_mode = is_int
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        x = self._xfer
        if x is None or x.kind != "upload":
            last = self._last_upload
            if (x is None and last is not None and last[0] == partner and last[1] == mtype
                    and msg.seq == last[2] - 1):
                self._ack(partner, ACCEPTED, mtype, last[3])  # the GCS missed our final ACK
            else:
                self.stats.stray += 1
            return
        x.last_recv = now
        if mtype != x.mission_type:
            # PX4 answers ERROR and goes on with the transfer: typically a late copy of the
            # previous upload's last item
            self.stats.stray += 1
            self._ack(partner, ERROR, x.mission_type)
            return
        if msg.seq != x.next_seq:
            self.stats.out_of_order_items += 1
            return
        item = self._to_item(msg, is_int)
        result = validate_item(item, is_int)
        if result == ACCEPTED:
            result = self._check_plan_item(item, mtype)
        if result != ACCEPTED:
            self._fail(x, result)
            return
        if x.resent:
            self.rtt.answered()
        else:
            self.rtt.sample(now - x.first_sent)
        x.crc = crc32part(self._crc_bytes(msg, is_int), x.crc)
        if msg.current:
            x.current_seq = msg.seq
        x.items.append(item)
        x.next_seq += 1
        if x.next_seq < x.count:
            self._request(x, now)
            return
        self._finish_upload(x)

    @staticmethod
    def _check_plan_item(item: MissionItem, mtype: int) -> int:
        if mtype == MISSION and item.command in FENCE_OR_RALLY:
            return ERROR
        if mtype == FENCE and item.command in (5001, 5002) and int(item.param1 + 0.5) < 3:
            return ERROR
        return ACCEPTED

    def _fail(self, x: _Transfer, result: int) -> None:
        self.stats.uploads_rejected += 1
        self._ack(x.partner, result, x.mission_type)
        self._xfer = None

    def _finish_upload(self, x: _Transfer) -> None:
        self._xfer = None
        self.stats.uploads_accepted += 1
        plan = Plan(x.mission_type, tuple(x.items), x.crc)
        self._last_upload = (x.partner, x.mission_type, x.count, x.crc)
        active = self.plans[x.mission_type]
        if not (x.mission_type == MISSION and active.count and active.crc == plan.crc):
            self._store(plan, max(x.current_seq, 0))
        self._ack(x.partner, ACCEPTED, x.mission_type, plan.crc)

    def _store(self, plan: Plan, current_seq: int) -> None:
        self.plans[plan.mission_type] = plan
        if self._on_plan is not None:
            self._on_plan(plan, current_seq)

    @staticmethod
    def _to_item(msg: Any, is_int: bool) -> MissionItem:
        x, y = msg.x, msg.y
        if not is_int:
            # legacy MISSION_ITEM: float degrees for global frames
            if msg.frame in GLOBAL_FRAMES_INT and math.isfinite(x) and math.isfinite(y):
                x, y = int(round(x * 1e7)), int(round(y * 1e7))
            else:
                x = int(x) if math.isfinite(x) else 0
                y = int(y) if math.isfinite(y) else 0
        return MissionItem(seq=msg.seq, frame=msg.frame, command=msg.command,
                           current=msg.current, autocontinue=msg.autocontinue,
                           param1=float(msg.param1), param2=float(msg.param2),
                           param3=float(msg.param3), param4=float(msg.param4),
                           x=int(x), y=int(y), z=float(msg.z),
                           mission_type=int(getattr(msg, "mission_type", 0) or 0))

    @staticmethod
    def _crc_bytes(msg: Any, is_int: bool) -> bytes:
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        if is_int:
            return item_crc_bytes(msg.frame, msg.command, msg.autocontinue, params,
                                  msg.x, msg.y, msg.z)
        head = struct.pack("<BHB4f", msg.frame, msg.command, msg.autocontinue, *params)
        return head + struct.pack("<fff", msg.x, msg.y, msg.z)

    def _on_gcs_ack(self, msg: Any, now: float) -> None:
        x = self._xfer
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if x is None or x.partner != partner:
            self.stats.stray += 1
            return
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if x.kind == "download":
            # PX4 ends a download only on an ACK of its own plan type: a late copy of the
            # previous download's final ACK must not end the next one
            if mtype != x.mission_type:
                self.stats.stray += 1
                return
            x.last_recv = now
            self._xfer = None
            return
        x.last_recv = now
        if msg.type == UNSUPPORTED:  # the GCS does not do INT: toggle, as PX4 does
            self._int_mode = not self._int_mode
            self._request(x, now)
            return
        if msg.type == OPERATION_CANCELLED:  # the stored plan is unchanged
            self._xfer = None
            return
        # PX4 only logs any other ACK during an upload (e.g. a late copy of a download's
        # final ACCEPTED): the upload goes on
        self.stats.stray += 1

    # ------------------------------------------------------------------ download
    def _on_request_list(self, msg: Any, now: float) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        x = self._xfer
        if x is not None and not (x.kind == "download" and x.partner == partner):
            self.stats.busy_rejections += 1
            self._text("IGN REQUEST LIST: Busy")
            return
        if mtype not in self.plans:
            self._ack(partner, ERROR, mtype)
            return
        plan = self.plans[mtype]
        self._xfer = None
        if plan.count:
            self._xfer = _Transfer("download", partner, mtype, plan.count, last_recv=now,
                                   last_sent=now)
        self.stats.downloads += 1
        self._send(mavlink.MAVLink_mission_count_message(
            partner[0], partner[1], plan.count, mtype, plan.crc))

    def _on_request(self, msg: Any, now: float) -> None:
        is_int = msg.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT
        if is_int:
            self._int_mode = True
        x = self._xfer
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if x is None or x.kind != "download" or x.partner != partner:
            self.stats.stray += 1
            return
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if mtype != x.mission_type:
            # PX4 ignores a request of another plan type (a late copy from the previous
            # download) without ending this one
            self.stats.stray += 1
            return
        x.last_recv = now
        seq = int(msg.seq)
        if not (seq == x.next_seq or seq == x.next_seq - 1) or seq >= x.count:
            self._ack(partner, ERROR, x.mission_type)
            self._xfer = None
            return
        if seq == x.next_seq:
            x.next_seq += 1
        self._send_item(x, seq, now)

    def _send_item(self, x: _Transfer, seq: int, now: float) -> None:
        it = self.plans[x.mission_type].items[seq]
        current = 1 if (x.mission_type == MISSION and seq == self.current_seq()) else 0
        if x.mission_type != MISSION:
            current = it.current
        x.last_sent = now
        self._send(mavlink.MAVLink_mission_item_int_message(
            x.partner[0], x.partner[1], seq, it.frame, it.command, current, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, x.mission_type))

    # ------------------------------------------------------------------ clear / current
    def _on_clear_all(self, msg: Any, now: float) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if self._xfer is not None:
            self.stats.busy_rejections += 1
            self._text("WPM: IGN CLEAR CMD: Busy")
            return
        types = (MISSION, FENCE, RALLY) if mtype == ALL else (mtype,)
        if any(t not in self.plans for t in types):
            self._ack(partner, ERROR, mtype)
            return
        for t in types:
            self._store(Plan(t), 0)
        self._ack(partner, ACCEPTED, mtype, 0)

    def _on_set_current(self, msg: Any, now: float) -> None:
        if self._xfer is not None:
            self._text("WPM: IGN WP CURR CMD: Busy")
            return
        if not 0 <= msg.seq < self.plans[MISSION].count:
            self._text("WPM: WP CURR CMD: Not in list")
            return
        if self._set_current_cb is not None:
            self._set_current_cb(int(msg.seq))

    _HANDLERS: dict[int, Callable[[MissionServer, Any, float], None]] = {
        mavlink.MAVLINK_MSG_ID_MISSION_COUNT: _on_count,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT: _on_item,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM: _on_item,
        mavlink.MAVLINK_MSG_ID_MISSION_ACK: _on_gcs_ack,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: _on_request_list,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT: _on_request,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST: _on_request,
        mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: _on_clear_all,
        mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT: _on_set_current,
    }
