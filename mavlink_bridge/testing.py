"""A small vehicle-side mission responder for tests and benchmarks (not the SITL).

Why here: mavlink_bridge must not depend on sitl/, yet its client has to be tested against
a vehicle that behaves like PX4 (docs/protocol.md#px4-vehicle-side) or ArduPilot
(docs/protocol.md#ardupilot-vehicle-side). FakeVehicle is
event driven: feed it messages (`handle`) and call `poll()` for its timers, or let
`attach_sim` / `VehicleThread` do that over the in-process link or a real socket.

PX4 rules copied: address check, one transfer at a time, re-request every 250 ms, abort
after 5 s of silence, out-of-order items dropped, duplicated MISSION_COUNT before item 0
re-requests item 0 and after it gets ERROR without resetting, exactly one final ACK
(re-sent if the last item arrives again), opaque id = CRC32 of the items, atomic swap,
mission/fence/rally kept apart, strict download order (expected or previous seq, else
ERROR and abort), an ACK from the GCS ends a download. ArduPilot flavour: requests with
legacy MISSION_REQUEST, seq 0 replaced by its home, no re-ACK of a repeated last item.
"""

from __future__ import annotations

import logging
import struct
import threading
import zlib
from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge.connection import MavConnection
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.link import SimEndpoint
from mission_planner.mission_items import MissionItem

log = logging.getLogger(__name__)

IDLE, RECEIVING, SENDING = "idle", "receiving", "sending"
ACCEPTED, ERROR, NO_SPACE, UNSUPPORTED_FRAME = 0, 1, 4, 2
_ITEM_CRC = struct.Struct("<BHBffffiif")


def plan_crc(items: list[MissionItem]) -> int:
    """PX4-style opaque id: CRC32 over frame, command, autocontinue, params, x, y, z."""
    crc = 0
    for it in items:
        crc = zlib.crc32(_ITEM_CRC.pack(it.frame, it.command, it.autocontinue, it.param1,
                                        it.param2, it.param3, it.param4, it.x, it.y, it.z),
                         crc)
    return crc or 1


@dataclass
class VehicleStats:
    requests_sent: int = 0
    items_dropped: int = 0
    acks_sent: int = 0
    final_acks_suppressed: int = 0
    uploads_completed: int = 0
    downloads_completed: int = 0
    aborted: int = 0
    busy_errors: int = 0
    wrong_address: int = 0


@dataclass
class FakeVehicle:
    conn: MavConnection
    flavour: str = "px4"
    capacity: int = 1000
    retry_s: float = 0.25
    abort_s: float = 5.0
    home: tuple[int, int, float] = (473977420, 85455940, 488.0)
    drop_final_acks: int = 0
    """Test knob: suppress this many final upload ACKs (as if lost on the link)."""
    heartbeat: bool = True
    heartbeat_period: float = 1.0
    plans: dict[int, list[MissionItem]] = field(default_factory=lambda: {0: [], 1: [], 2: []})
    opaque: dict[int, int] = field(default_factory=lambda: {0: 0, 1: 0, 2: 0})
    stats: VehicleStats = field(default_factory=VehicleStats)

    def __post_init__(self) -> None:
        self.state = IDLE
        self.partner: tuple[int, int] = (0, 0)
        self.mtype = 0
        self.count = 0
        self.expected = 0
        self.buffer: list[MissionItem] = []
        self.last_request = 0.0
        self.last_recv = 0.0
        self.last_heartbeat = -1e9
        # (partner, mission type, last seq, opaque id) of the last completed upload
        self.completed: tuple[tuple[int, int], int, int, int] | None = None

    @property
    def sysid(self) -> int:
        return self.conn.system_id

    @property
    def compid(self) -> int:
        return self.conn.component_id

    # ---------------------------------------------------------------- drivers

    def attach_sim(self, endpoint: SimEndpoint, poll_period: float = 0.05) -> None:
        """Drive from the in-process link: parse arrivals, poll on the virtual clock."""

        def arrive(data: bytes) -> None:
            for m in self.conn.feed(data):
                self.handle(m)

        endpoint.on_receive = arrive
        endpoint.scheduler.every(poll_period, self.poll)

    # ---------------------------------------------------------------- sending

    def _ack(self, partner: tuple[int, int], mtype: int, result: int, opaque: int = 0) -> None:
        self.conn.mav.mission_ack_send(partner[0], partner[1], result, mtype, opaque)
        self.stats.acks_sent += 1

    def _request(self) -> None:
        if self.flavour == "ardupilot":
            self.conn.mav.mission_request_send(self.partner[0], self.partner[1], self.expected,
                                               self.mtype)
        else:
            self.conn.mav.mission_request_int_send(self.partner[0], self.partner[1],
                                                   self.expected, self.mtype)
        self.last_request = self.conn.now()
        self.stats.requests_sent += 1

    def _send_item(self, partner: tuple[int, int], it: MissionItem) -> None:
        self.conn.mav.mission_item_int_send(
            partner[0], partner[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)

    # ---------------------------------------------------------------- timers

    def poll(self) -> None:
        now = self.conn.now()
        if self.heartbeat and now - self.last_heartbeat >= self.heartbeat_period:
            self.last_heartbeat = now
            autopilot = (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self.flavour == "ardupilot"
                         else mavlink.MAV_AUTOPILOT_PX4)
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, autopilot,
                                         mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                         mavlink.MAV_STATE_STANDBY)
        if self.state == IDLE:
            return
        if now - self.last_recv > self.abort_s:
            log.debug("vehicle %d: transfer timeout", self.sysid)
            self.stats.aborted += 1
            self.state = IDLE
            return
        if self.state == RECEIVING and now - self.last_request >= self.retry_s:
            self._request()

    # ---------------------------------------------------------------- messages

    def handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            self._on_command_long(msg)
            return
        if not kind.startswith("MISSION_"):
            return
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        if ts is None:
            return
        if ts != self.sysid or tc not in (self.compid, 190, 0):
            self.stats.wrong_address += 1
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0))
        handler = getattr(self, "_on_" + kind.lower(), None)
        if handler is not None:
            handler(msg, sender, mtype)

    def _on_mission_count(self, msg: Any, sender: tuple[int, int], mtype: int) -> None:
        count = int(msg.count)
        if mtype not in self.plans:
            self._ack(sender, mtype, ERROR)
            return
        if self.state == RECEIVING:
            self.last_recv = self.conn.now()
            if sender == self.partner and self.expected == 0 and mtype == self.mtype:
                self._request()  # a repeat of the same MISSION_COUNT
            else:
                self.stats.busy_errors += 1
                self._ack(sender, mtype, ERROR)  # busy; the ongoing transfer goes on
            return
        if self.state == SENDING:
            self.stats.busy_errors += 1
            self._ack(sender, mtype, ERROR)
            return
        if count > self.capacity:
            self._ack(sender, mtype, NO_SPACE)
            return
        if count == 0:
            self.plans[mtype] = []
            self.opaque[mtype] = 0
            self._ack(sender, mtype, ACCEPTED, 0)
            return
        self.state, self.partner, self.mtype, self.count = RECEIVING, sender, mtype, count
        self.expected, self.buffer, self.completed = 0, [], None
        self.last_recv = self.conn.now()
        self._request()

    def _on_mission_item_int(self, msg: Any, sender: tuple[int, int], mtype: int) -> None:
        seq = int(msg.seq)
        if self.state != RECEIVING or sender != self.partner:
            c = self.completed
            if (self.state == IDLE and c is not None and c[0] == sender and c[1] == mtype
                    and c[2] == seq and self.flavour == "px4"):
                self._final_ack(sender, mtype, c[3])  # GCS missed the final ACK
            return
        self.last_recv = self.conn.now()
        if mtype != self.mtype:
            self._ack(sender, mtype, ERROR)
            self.state = IDLE
            return
        if seq != self.expected:
            self.stats.items_dropped += 1
            return
        item = MissionItem(seq, int(msg.frame), int(msg.command), int(msg.current),
                           int(msg.autocontinue), float(msg.param1), float(msg.param2),
                           float(msg.param3), float(msg.param4), int(msg.x), int(msg.y),
                           float(msg.z), mtype)
        if mtype == 0 and item.command >= 5000:
            self._ack(sender, mtype, ERROR)
            self.state = IDLE
            return
        if item.frame not in (0, 2, 3, 5, 6):
            self._ack(sender, mtype, UNSUPPORTED_FRAME)
            self.state = IDLE
            return
        self.buffer.append(item)
        self.expected += 1
        if self.expected < self.count:
            self._request()
            return
        plan = self.buffer
        if self.flavour == "ardupilot" and mtype == 0:
            h = self.home
            plan[0] = MissionItem(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, h[0], h[1], h[2], 0)
        crc = plan_crc(plan)
        if crc != self.opaque[mtype]:  # identical re-upload keeps the active plan
            self.plans[mtype], self.opaque[mtype] = plan, crc
        self.state = IDLE
        self.completed = (sender, mtype, seq, crc)
        self.stats.uploads_completed += 1
        self._final_ack(sender, mtype, crc)

    def _final_ack(self, sender: tuple[int, int], mtype: int, crc: int) -> None:
        if self.drop_final_acks > 0:
            self.drop_final_acks -= 1
            self.stats.final_acks_suppressed += 1
            return
        self._ack(sender, mtype, ACCEPTED, crc)

    def _on_mission_request_list(self, msg: Any, sender: tuple[int, int], mtype: int) -> None:
        if mtype not in self.plans or self.state == RECEIVING:
            return  # PX4: "ignored, already active"
        self.state, self.partner, self.mtype, self.expected = SENDING, sender, mtype, 0
        self.last_recv = self.conn.now()
        plan = self.plans[mtype]
        self.conn.mav.mission_count_send(sender[0], sender[1], len(plan), mtype,
                                         self.opaque[mtype])
        if not plan:
            self.state = IDLE

    def _on_mission_request_int(self, msg: Any, sender: tuple[int, int], mtype: int) -> None:
        if self.state != SENDING or sender != self.partner or mtype != self.mtype:
            return
        self.last_recv = self.conn.now()
        seq = int(msg.seq)
        plan = self.plans[mtype]
        if seq == self.expected or seq == self.expected - 1:
            if seq >= len(plan):
                self._ack(sender, mtype, ERROR)
                self.state = IDLE
                return
            self._send_item(sender, plan[seq])
            self.expected = max(self.expected, seq + 1)
        else:
            self._ack(sender, mtype, ERROR)
            self.stats.aborted += 1
            self.state = IDLE

    _on_mission_request = _on_mission_request_int

    def _on_mission_ack(self, msg: Any, sender: tuple[int, int], mtype: int) -> None:
        if sender != self.partner or mtype != self.mtype:
            return
        if self.state == SENDING:
            self.state = IDLE
            self.stats.downloads_completed += 1
        elif self.state == RECEIVING and int(msg.type) == 15:  # OPERATION_CANCELLED
            self.state = IDLE

    def _on_mission_clear_all(self, msg: Any, sender: tuple[int, int], mtype: int) -> None:
        if self.state != IDLE:
            return
        for t in (self.plans if mtype == 255 else [mtype]):
            if t in self.plans:
                self.plans[t] = []
                self.opaque[t] = 0
        self._ack(sender, mtype, ACCEPTED)

    def _on_mission_set_current(self, msg: Any, sender: tuple[int, int], mtype: int) -> None:
        seq = int(msg.seq)
        if 0 <= seq < len(self.plans[0]):
            self.conn.mav.mission_current_send(seq, len(self.plans[0]), 2, 2, self.opaque[0],
                                               self.opaque[1], self.opaque[2])


    def _on_command_long(self, msg: Any) -> None:
        if msg.target_system != self.sysid or msg.target_component not in (self.compid, 0):
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if int(msg.command) != 224:
            self.conn.mav.command_ack_send(int(msg.command), 3, 0, 0, sender[0], sender[1])
            return
        seq = int(msg.param1)
        ok = 0 <= seq < len(self.plans[0])
        self.conn.mav.command_ack_send(224, 0 if ok else 2, 0, 0, sender[0], sender[1])
        if ok:
            self.conn.mav.mission_current_send(seq, len(self.plans[0]), 2, 2, self.opaque[0],
                                               self.opaque[1], self.opaque[2])


class VehicleThread:
    """Run a FakeVehicle on a real connection in a background thread."""

    def __init__(self, vehicle: FakeVehicle, tick: float = 0.02) -> None:
        self.vehicle = vehicle
        self.tick = tick
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-vehicle", daemon=True)

    def start(self) -> VehicleThread:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def __enter__(self) -> VehicleThread:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        v = self.vehicle
        while not self._stop.is_set():
            msg = v.conn.recv(self.tick)
            if msg is not None:
                v.handle(msg)
            v.poll()
