"""One simulated vehicle: its MAVLink endpoint on top of the navigator and models.

Its autopilot family (PX4 by default, ArduCopter with `VehicleOptions.autopilot`) is a
personality (sitl/personality.py, sitl/ardupilot.py): HEARTBEAT fields and custom modes,
mode and arming commands, the mission server's flavour, MISSION_CURRENT and parameters.
What it speaks as PX4 (docs/sitl.md): HEARTBEAT at 1 Hz with MAV_AUTOPILOT_PX4 and
PX4 custom modes; AUTOPILOT_VERSION with MISSION_INT | COMMAND_INT | MAVLINK2 | FENCE | RALLY
capability bits; a COMMAND_ACK for every COMMAND_LONG / COMMAND_INT addressed to it (unknown
commands UNSUPPORTED); the mission protocol (sitl/mission_server.py); MISSION_CURRENT at
1 Hz and on change with total / mission_state / mission_mode / mission_id / fence_id /
rally_points_id; MISSION_ITEM_REACHED on each item (repeated 10 times at 1 Hz, as PX4);
telemetry GLOBAL_POSITION_INT, ATTITUDE, SYS_STATUS, EXTENDED_SYS_STATE, HOME_POSITION at
PX4's onboard-link default rates in simulated time (SET_MESSAGE_INTERVAL changes them);
sensor reports as TUNNEL observation messages (mission_planner/sensing.py; none with
`VehicleOptions.sensor` off); a few parameters (sitl/params.py); lockstep STEP messages
when the fleet runs in lockstep (sitl/fleet.py).

Sockets are not here: the fleet feeds received datagrams to `receive()` and sends what
`take_datagrams()` returns (several MAVLink frames per datagram, as PX4 packs its UDP
output). Nothing a peer sends can raise out of `receive()`: every malformed input is counted
in `stats`.

With `VehicleOptions.signing_key` (docs/protocol.md#4-signing) every frame the vehicle sends is
signed (sitl/wire.py FrameSigner, one timestamp stream per vehicle) and only correctly
signed, fresh packets are handled; unsigned, badly signed and replayed ones are dropped
and counted in `stats.signing`. Without a key nothing changes, and the hot telemetry path
costs one extra branch per frame.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import fastcrc
import numpy as np

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.observations import (
    PAYLOAD_TYPE_OBSERVATION,
    Observation,
    ObservationReceiver,
    encode_observation,
    tunnel_payload,
)
from mission_planner.geodesy import georef_for
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import Scenario, UavSpec
from mission_planner.sensing import CellSensor, Reading
from sitl.flight_models import IdealModel, ModelParams, make_model
from sitl.mission_server import MISSION, Plan
from sitl.navigator import (
    MAIN_AUTO,
    SUB_LAND,
    SUB_LOITER,
    SUB_MISSION,
    SUB_RTL,
    Navigator,
)
from sitl.params import ParamServer
from sitl.personality import (
    R_ACCEPTED,
    R_DENIED,
    R_UNSUPPORTED,
    Handler,
    as_int,
    land_command,
    make_personality,
    rtl_command,
)
from sitl.sensors import Shooter
from sitl.wire import (
    FrameEncoder,
    FrameSigner,
    SignatureChecker,
    SigningCounts,
    SigningParser,
)

log = logging.getLogger(__name__)

M = mavlink
MAX_DATAGRAM = 1400
_GPI = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_ATT = M.MAVLINK_MSG_ID_ATTITUDE
_mcrf4xx = fastcrc.crc16.mcrf4xx

# PX4 onboard-link default stream rates, Hz (docs/sitl.md#what-a-vehicle-speaks)
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}


@dataclass
class VehicleStats:
    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0  # bad CRC, truncated, garbage, unknown ids (pymavlink BAD_DATA)
    rx_parser_resets: int = 0
    rx_not_for_us: int = 0
    handler_errors: int = 0
    commands: int = 0
    commands_unsupported: int = 0
    tunnel_rx: int = 0
    tunnel_malformed: int = 0
    tx_messages: int = 0
    tx_datagrams: int = 0
    observations_sent: int = 0
    signing: SigningCounts = field(default_factory=SigningCounts)  # all zero without a key
    sensed_cells: list[tuple[int, int]] = field(default_factory=list)


@dataclass(frozen=True)
class VehicleOptions:
    model: str = "ideal"
    seed: int = 0
    lethal: bool = False
    telemetry: bool = True
    telemetry_cap_hz: float | None = None  # cap of every stream, simulated-time Hz
    heartbeat_interval_s: float = 1.0       # simulated seconds
    retry_s: float = 0.25
    timeout_s: float = 5.0
    home_amsl: float = 0.0
    model_params: ModelParams | None = None
    signing_key: bytes | None = field(default=None, repr=False)  # 32 bytes: sign and check
    signing_link_id: int = 0
    autopilot: str = "px4"      # the personality: "px4" or "ardupilot"
    sensor: bool = True         # send sensor reports (TUNNEL observations)
    ready_after_s: float = 5.0  # ArduPilot: simulated seconds from boot to GPS / EKF ready

    def __post_init__(self) -> None:
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")
        make_personality(self.autopilot)  # ValueError on an unknown name


class Vehicle:
    """A simulated vehicle for UAV `uav` of `scenario` with MAVLink system id `sysid`."""

    def __init__(self, scenario: Scenario, uav: UavSpec, sysid: int,
                 options: VehicleOptions | None = None) -> None:
        self.opts = opts = options or VehicleOptions()
        self.scenario = scenario
        self.uav = uav
        self.sysid = sysid
        self.compid = 1
        self.georef = georef_for(scenario.grid)
        s = scenario.grid.cell_size_m
        self.home_xy = ((uav.start[0] + 0.5) * s, (uav.start[1] + 0.5) * s)
        self.home_latlon = self.georef.cell_center(uav.start)
        self.mav_type = 1 if opts.model == "plane" else 2
        h = math.radians(scenario.grid.heading_deg)
        self._cos_h, self._sin_h, self._heading = math.cos(h), math.sin(h), h
        self.stats = VehicleStats()
        key = opts.signing_key
        self.enc = FrameEncoder(sysid, self.compid, None if key is None else
                                FrameSigner(key, opts.signing_link_id))
        self._checker = None if key is None else SignatureChecker(key, self.stats.signing)
        self._parser = self._new_parser()
        self.alive = True
        self.shot_at: tuple[int, int] | None = None
        model = make_model(opts.model, opts.model_params)
        if isinstance(model, IdealModel):
            model.lattice_m = scenario.grid.cell_size_m
        self.nav = Navigator(model, self.georef,
                             self.home_xy, uav.speed_mps, home_amsl=opts.home_amsl,
                             fence_action=scenario.geofence.action,
                             on_reached=self._on_reached, on_current=self.current_changed,
                             on_text=lambda text, sev: self.ap.nav_text(text, sev))
        self.ap = make_personality(opts.autopilot)
        self.ap.attach(self)
        self.server = self.ap.make_server(self)
        self.params = ParamServer(sysid, self.compid, self.ap.params(), self.send_msg,
                                  self.ap.param_changed, c_cast=self.ap.param_c_cast)
        self._commands: dict[int, Handler] = {**self._COMMANDS, **self.ap.commands()}
        self.sensor = CellSensor(scenario, sysid, opts.seed)
        self.shooter = Shooter(scenario, sysid, opts.seed, opts.lethal)
        self.obs_rx = ObservationReceiver(grid_size=(scenario.grid.nx, scenario.grid.ny))
        self.obs_seq = 0
        self.observations: list[Observation] = []
        self.t = 0.0
        # streams: msgid -> interval (s, simulated; <= 0 disabled), next due time
        self.intervals: dict[int, float] = {}
        self.default_rates = {**DEFAULT_RATES_HZ, **self.ap.extra_streams}
        for mid, hz in self.default_rates.items():
            self.intervals[mid] = self._capped(1.0 / hz) if opts.telemetry else -1.0
        self._due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self._iv_gpi = self.intervals[_GPI]
        self._iv_att = self.intervals[_ATT]
        self._hb_due = 0.0
        self._mc_due = 0.0
        self._reached_seq = -1
        self._reached_left = 0
        self._reached_due = 0.0
        self._cur: list[bytes] = []
        self._cur_len = 0
        self._dgrams: list[bytes] = []
        self._next_due = 0.0
        self._ll_ref: tuple[float, ...] | None = None
        self.urgent = False  # output that should not wait for the next periodic flush
        self.on_lockstep_ack: Callable[[int], None] | None = None
        self.lockstep_wake_s = math.inf   # the last ACK's wake-up time
        self.last_report_time = 0.0
        self._forced: list[bytes] = []

    # ------------------------------------------------------------------ output
    def _capped(self, interval: float) -> float:
        cap = self.opts.telemetry_cap_hz
        return max(interval, 1.0 / cap) if cap and cap > 0 else interval

    def _emit(self, frame: bytes) -> None:
        if self._cur_len + len(frame) > MAX_DATAGRAM and self._cur:
            self._dgrams.append(b"".join(self._cur))
            self._cur, self._cur_len = [], 0
        self._cur.append(frame)
        self._cur_len += len(frame)
        self.stats.tx_messages += 1

    def _emit_all(self, frames: list[bytes]) -> None:
        for f in frames:
            self._emit(f)
        self.urgent = True

    def send_msg(self, msg: Any) -> None:
        if self.alive:
            self._emit(self.enc.pack_msg(msg))
            self.urgent = True

    def take_datagrams(self) -> list[bytes]:
        self.urgent = False
        if self._cur:
            self._dgrams.append(b"".join(self._cur))
            self._cur, self._cur_len = [], 0
        out, self._dgrams = self._dgrams, []
        if not self.alive:
            out = []
        if self._forced:
            out, self._forced = out + self._forced, []
        self.stats.tx_datagrams += len(out)
        return out

    def statustext(self, text: str, severity: int = 6) -> None:
        self.send_msg(M.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    # ------------------------------------------------------------------ input
    def _new_parser(self) -> Any:
        if self._checker is not None:  # the checker (stream timestamps) outlives parsers
            return SigningParser(self._checker)
        p = M.MAVLink(None, 0, 0)
        p.robust_parsing = True
        return p

    def receive(self, data: bytes, proto_now: float) -> None:
        """One received datagram. Never raises."""
        if not self.alive:
            return
        self.stats.rx_datagrams += 1
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:
            log.debug("sys %d: parser failure", self.sysid, exc_info=True)
            self.stats.rx_parser_resets += 1
            self._parser = self._new_parser()
            return
        for msg in msgs:
            try:
                self._handle(msg, proto_now)
            except Exception:
                log.warning("sys %d: error handling %s", self.sysid,
                            getattr(msg, "get_type", lambda: "?")(), exc_info=True)
                self.stats.handler_errors += 1

    def _handle(self, msg: Any, proto_now: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA" or mtype.startswith("UNKNOWN"):
            if self._checker is not None and self._checker.signing_rejection(msg):
                return  # counted in stats.signing
            self.stats.rx_bad += 1
            return
        self.stats.rx_messages += 1
        mid = msg.get_msgId()
        if self.server.handle(msg, proto_now) or self.params.handle(msg):
            return
        if mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            self._command(msg)
        elif mid == M.MAVLINK_MSG_ID_TUNNEL:
            self.stats.tunnel_rx += 1
            if msg.payload_type == ls.PAYLOAD_TYPE_LOCKSTEP:
                self._lockstep_in(msg)
                return
            before = self.obs_rx.stats.malformed
            self.obs_rx.handle_message(msg)
            self.stats.tunnel_malformed += self.obs_rx.stats.malformed - before
        elif mid == M.MAVLINK_MSG_ID_SET_MODE and msg.target_system == self.sysid:
            self.ap.set_mode_message(msg)

    def _lockstep_in(self, msg: Any) -> None:
        if msg.target_system not in (self.sysid, 0):
            self.stats.rx_not_for_us += 1
            return
        try:
            m = ls.decode(bytes(msg.payload)[:min(int(msg.payload_length), 128)])
        except ValueError:
            self.stats.tunnel_malformed += 1
            return
        if isinstance(m, ls.Ack) and self.on_lockstep_ack is not None:
            self.lockstep_wake_s = m.wake_s
            self.on_lockstep_ack(m.step)

    # ------------------------------------------------------------------ lockstep
    def lockstep_state(self, at_centre: bool) -> tuple[int, tuple[int, int], tuple[int, int]]:
        """(state, last cell centre reached, next centre) for a lockstep STEP."""
        nav = self.nav
        last = self.sensor.last or self.uav.start
        if not self.alive:
            return ls.STATE_LOST, self.shot_at or last, (-1, -1)
        if nav.goal_reached or (nav.complete and nav.items):
            return ls.STATE_DONE, last, (-1, -1)
        if not (nav.armed and nav.started):
            return ls.STATE_GROUND, last, (-1, -1)
        return (ls.STATE_AT_CENTRE if at_centre else ls.STATE_FLYING), last, self._next_centre(last)

    def _next_centre(self, last: tuple[int, int]) -> tuple[int, int]:
        """The next cell centre on the way to the current mission item's position: one
        8-connected step from the last centre toward it (legs join cell centres)."""
        nav = self.nav
        if not nav.items or nav.current >= len(nav.items):
            return (-1, -1)
        s = self.scenario.grid.cell_size_m
        for n in nav.items[nav.current:]:
            if not n.has_pos:
                continue
            tx, ty = math.floor(n.x / s), math.floor(n.y / s)
            if (tx, ty) == last:
                continue
            dx = (tx > last[0]) - (tx < last[0])
            dy = (ty > last[1]) - (ty < last[1])
            return (last[0] + dx, last[1] + dy)
        return (-1, -1)

    def send_step(self, step: ls.Step) -> None:
        """A lockstep STEP to this vehicle's agent (sent even once shot down: it is the
        simulator telling the agent, not the vehicle talking)."""
        payload = ls.encode_step(step)
        n, data = ls.tunnel_fields(payload)
        frame = self.enc.pack_msg(M.MAVLink_tunnel_message(0, 0, ls.PAYLOAD_TYPE_LOCKSTEP, n,
                                                           data))
        self._forced.append(frame)
        self.urgent = True

    def heartbeat_now(self) -> None:
        """A HEARTBEAT outside the simulated-time schedule (while lockstep holds time)."""
        if self.alive:
            self._emit(self.enc.pack_values(M.MAVLink_heartbeat_message, *self.heartbeat_values()))
            self.urgent = True

    # ------------------------------------------------------------------ commands
    def _command(self, msg: Any) -> None:
        if msg.target_system not in (self.sysid, 0) or msg.target_component not in (
                self.compid, 0):
            self.stats.rx_not_for_us += 1
            return
        self.stats.commands += 1
        is_long = msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_LONG
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if is_long:
            p += [msg.param5, msg.param6, msg.param7]
        else:
            p += [msg.x / 1e7, msg.y / 1e7, msg.z]
        cmd = int(msg.command)
        handler = self._commands.get(cmd)
        followups: list[Any] = []
        if handler is None:
            result = R_UNSUPPORTED
            self.stats.commands_unsupported += 1
        else:
            result = handler(self, p, followups)
        self.send_msg(M.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                    msg.get_srcComponent()))
        for f in followups:
            if callable(f):
                f()  # a frame built at send time (telemetry asked for by REQUEST_MESSAGE)
            else:
                self.send_msg(f)

    def common_command(self, cmd: int, p: list[float], out: list[Any]) -> int:
        """The vehicle's own handling of `cmd`, for a personality that wraps it."""
        return self._COMMANDS[cmd](self, p, out)

    def _cmd_request_message(self, p: list[float], out: list[Any]) -> int:
        mid = as_int(p[0], 0, 0xFFFFFF)
        if mid is None:
            return R_DENIED
        m = self.message_for(mid)
        if m is None:
            return R_UNSUPPORTED
        out.append(m)
        return R_ACCEPTED

    def _cmd_autopilot_caps(self, p: list[float], out: list[Any]) -> int:
        out.append(self.autopilot_version())
        return R_ACCEPTED

    def _cmd_set_interval(self, p: list[float], out: list[Any]) -> int:
        mid_ = as_int(p[0], 0, 0xFFFF)
        if mid_ is None or not math.isfinite(p[1]):
            return R_DENIED
        mid, us = mid_, p[1]
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT or mid not in self.intervals:
            return R_UNSUPPORTED if mid not in self.intervals else R_DENIED
        if us < 0:
            self.intervals[mid] = -1.0
        elif us == 0:
            self.intervals[mid] = self._capped(1.0 / self.default_rates[mid])
        else:
            self.intervals[mid] = self._capped(us / 1e6)
        self._due[mid] = self.t
        self._next_due = min(self._next_due, self.t - 1e-9)
        self._iv_gpi, self._iv_att = self.intervals[_GPI], self.intervals[_ATT]
        return R_ACCEPTED

    def _cmd_get_interval(self, p: list[float], out: list[Any]) -> int:
        mid_ = as_int(p[0], 0, 0xFFFF)
        if mid_ is None:
            return R_DENIED
        mid = mid_
        iv = self.intervals.get(mid)
        us = 0 if iv is None else (-1 if iv <= 0 else min(int(iv * 1e6), 2**31 - 1))
        out.append(M.MAVLink_message_interval_message(mid, us))
        return R_ACCEPTED

    def _cmd_change_speed(self, p: list[float], out: list[Any]) -> int:
        if p[1] == -2:
            self.nav.speed = self.nav.cruise
        elif math.isfinite(p[1]) and 0 < p[1] <= 300.0:
            self.nav.speed = float(p[1])
        elif p[1] != -1:
            return R_DENIED
        return R_ACCEPTED

    def _cmd_pause_continue(self, p: list[float], out: list[Any]) -> int:
        if p[0] == 0:
            self.nav.set_mode(MAIN_AUTO, SUB_LOITER)
            return R_ACCEPTED
        return R_ACCEPTED if self.nav.set_mode(MAIN_AUTO, SUB_MISSION) else R_DENIED

    def _cmd_reposition(self, p: list[float], out: list[Any]) -> int:
        lat, lon, alt = p[4], p[5], p[6]
        if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90
                and abs(lon) <= 180) or not self.nav.armed:
            return R_DENIED
        if math.isfinite(alt) and not -1000 <= alt <= 20000:
            return R_DENIED
        u, v = self.georef.latlon_to_grid(lat, lon)
        s = self.scenario.grid.cell_size_m
        z = alt - self.opts.home_amsl if math.isfinite(alt) else self.nav.st.alt
        self.nav.hold_at(float(u) * s, float(v) * s, z)
        return R_ACCEPTED

    _COMMANDS: dict[int, Handler] = {
        512: _cmd_request_message,          # MAV_CMD_REQUEST_MESSAGE
        520: _cmd_autopilot_caps,           # MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        511: _cmd_set_interval,             # MAV_CMD_SET_MESSAGE_INTERVAL
        510: _cmd_get_interval,             # MAV_CMD_GET_MESSAGE_INTERVAL
        21: land_command,                   # MAV_CMD_NAV_LAND
        20: rtl_command,                    # MAV_CMD_NAV_RETURN_TO_LAUNCH
        178: _cmd_change_speed,             # MAV_CMD_DO_CHANGE_SPEED
        193: _cmd_pause_continue,           # MAV_CMD_DO_PAUSE_CONTINUE
        192: _cmd_reposition,               # MAV_CMD_DO_REPOSITION
    }

    # ------------------------------------------------------------------ messages
    def autopilot_version(self) -> Any:
        return self.ap.autopilot_version()

    def heartbeat_values(self) -> tuple[int, ...]:
        return self.ap.heartbeat_values()

    def mission_current(self) -> Any:
        return self.ap.mission_current()

    def home_position(self) -> Any:
        lat, lon = self.home_latlon
        return M.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(self.opts.home_amsl * 1000),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.t * 1e6))

    def message_for(self, mid: int) -> Any | None:
        """The message REQUEST_MESSAGE asks for, or None if this vehicle has none."""
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return self.home_position()
        if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return self.mission_current()
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return M.MAVLink_heartbeat_message(*self._hb_fields())
        if mid == M.MAVLINK_MSG_ID_PROTOCOL_VERSION:
            return M.MAVLink_protocol_version_message(200, 100, 200, [0] * 8, [0] * 8)
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return M.MAVLink_extended_sys_state_message(0, self.nav.landed_state())
        if mid in (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_ATTITUDE):
            lat, lon = self.latlon()
            return lambda: self._emit_hot(mid == _GPI, mid == _ATT, lat, lon, self.t)
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS or mid in self.ap.extra_streams:
            return lambda: self._emit_all(self._telemetry_frames(mid, 0.0, 0.0))
        return None

    def _hb_fields(self) -> tuple[int, int, int, int, int, int]:
        cm, t, ap, base, status, ver = self.heartbeat_values()
        return (t, ap, base, cm, status, ver)

    def latlon(self) -> tuple[float, float]:
        s = self.scenario.grid.cell_size_m
        lat, lon = self.georef.grid_to_latlon(self.nav.st.x / s, self.nav.st.y / s)
        return float(lat), float(lon)

    # ------------------------------------------------------------------ local API
    def load_plan(self, items: list[MissionItem], mission_type: int = MISSION) -> Plan:
        """Install a plan as if it had been uploaded (same CRC, same atomic swap); for
        tests, benchmarks and in-process use. Call from the fleet's thread (call_soon)."""
        items = [replace(it, seq=k, mission_type=mission_type) for k, it in enumerate(items)]
        plan = self.ap.stored(items, mission_type)
        current = next((k for k, it in enumerate(items) if it.current), 0)
        self.server.plans[mission_type] = plan
        self.on_plan(plan, current)
        return plan

    def arm_and_start(self) -> bool:
        """Arm and start the mission (what a GCS does with two commands)."""
        return self.ap.arm_and_start()

    # ------------------------------------------------------------------ callbacks
    def on_plan(self, plan: Plan, current: int) -> None:
        self.ap.install_plan(plan, current)

    def current_changed(self, seq: int) -> None:
        self._mc_due = self.t  # MISSION_CURRENT goes out at once on a change
        self._next_due = min(self._next_due, self.t - 1e-9)

    def _on_reached(self, seq: int, now: float) -> None:
        if seq == self.nav.last_waypoint_seq and self.nav.started:
            self._sense_goal(seq, now)
        if not self.ap.reports_reached(seq):
            return
        self.send_msg(M.MAVLink_mission_item_reached_message(seq))
        self._reached_seq, self._reached_left = seq, self.ap.reached_repeats
        self._reached_due = self.t + 1.0
        self._next_due = min(self._next_due, self._reached_due - 1e-9)

    # ------------------------------------------------------------------ simulation
    def step(self, t: float, dt: float, proto_now: float) -> None:
        """Advance physics from t to t + dt (simulated), then run protocol timers."""
        if not self.alive:
            return
        if self.server.busy:
            self.server.tick(proto_now)
        self.nav.step(t, dt, self._sense)
        self.t = t + dt
        self.ap.tick(self.t)

    def _sense(self, now: float) -> bool:
        """Feed the position to the sensor; True if a cell was reported."""
        nav = self.nav
        if not self.alive:
            return False
        before = self.obs_seq
        if not (nav.armed and nav.started and not nav.goal_reached):
            self._report_all(self.sensor.stop())  # e.g. the goal, sensed just before it
            return self.obs_seq != before
        s = self.scenario.grid.cell_size_m
        st = nav.st
        self._report_all(self.sensor.sample(now, st.x / s, st.y / s, st.vx / s, st.vy / s))
        return self.obs_seq != before

    def _sense_goal(self, seq: int, now: float) -> None:
        """The goal waypoint was reached (within its acceptance radius, which a quad or a
        plane may keep farther than a quarter cell): the goal cell is sensed then at the
        latest, as a UAV senses at its goal (docs/model.md)."""
        n = self.nav.items[seq]
        s = self.scenario.grid.cell_size_m
        self._report_all(self.sensor.goal((math.floor(n.x / s), math.floor(n.y / s)), now))

    def _report_all(self, readings: list[Reading]) -> None:
        for r in readings:
            if self.alive:
                self._report(r)

    def _report(self, r: Reading) -> None:
        cell, t = r.cell, r.time_s
        obs = Observation(self.sysid, self.obs_seq, int(round(t * 1000)) & 0xFFFFFFFF, r.cells)
        self.obs_seq += 1
        self.observations.append(obs)
        self.stats.sensed_cells.append(cell)
        self.last_report_time = t
        if self.opts.sensor:
            payload = encode_observation(obs)
            self.send_msg(M.MAVLink_tunnel_message(0, 0, PAYLOAD_TYPE_OBSERVATION, len(payload),
                                                   tunnel_payload(payload)))
            self.stats.observations_sent += 1
        if cell != self.uav.start and self.shooter.shot_down(cell):
            self.alive = False
            self.shot_at = cell
            self._cur, self._cur_len, self._dgrams = [], 0, []
            log.info("sys %d shot down over cell %s at t=%.2f s", self.sysid, cell, t)

    def telemetry(self, lat: float, lon: float) -> None:
        """Emit every stream due at self.t (lat/lon of the current position given).

        GLOBAL_POSITION_INT and ATTITUDE (due nearly every step) take a hand-inlined path;
        the slower streams are only looked at when the earliest of them is due."""
        if not self.alive:
            return
        t = self.t
        due = self._due
        iv_g, iv_a = self._iv_gpi, self._iv_att
        g = iv_g > 0 and t >= due[_GPI] - 1e-9
        a = iv_a > 0 and t >= due[_ATT] - 1e-9
        if g or a:
            self._emit_hot(g, a, lat, lon, t)
            if g:
                nxt = due[_GPI] + iv_g
                due[_GPI] = nxt if nxt > t else t + iv_g
            if a:
                nxt = due[_ATT] + iv_a
                due[_ATT] = nxt if nxt > t else t + iv_a
        if t >= self._next_due:
            self._slow_streams(t, lat, lon)

    def _slow_streams(self, t: float, lat: float, lon: float) -> None:
        if t >= self._hb_due - 1e-9:
            self._emit(self.enc.pack_values(M.MAVLink_heartbeat_message, *self.heartbeat_values()))
            self._hb_due = max(self._hb_due + self.opts.heartbeat_interval_s, t)
        if t >= self._mc_due - 1e-9:
            self.send_msg(self.mission_current())
            self._mc_due = t + 1.0
        if self._reached_left > 0 and t >= self._reached_due:
            self.send_msg(M.MAVLink_mission_item_reached_message(self._reached_seq))
            self._reached_left -= 1
            self._reached_due = t + 1.0
        due = self._due
        nxt_any = min(self._hb_due, self._mc_due)
        if self._reached_left > 0:
            nxt_any = min(nxt_any, self._reached_due)
        for mid, iv in self.intervals.items():
            if iv <= 0 or mid in (_GPI, _ATT):
                continue
            if t >= due[mid] - 1e-9:
                for f in self._telemetry_frames(mid, lat, lon):
                    self._emit(f)
                nxt = due[mid] + iv
                due[mid] = nxt if nxt > t else t + iv
            if due[mid] < nxt_any:
                nxt_any = due[mid]
        self._next_due = nxt_any - 1e-9

    def _emit_hot(self, g: bool, a: bool, lat: float, lon: float, t: float) -> None:
        """GLOBAL_POSITION_INT and/or ATTITUDE framed inline (same bytes as pymavlink):
        header and payload in one struct call when the payload's last byte is non-zero
        (no MAVLink 2 truncation), else the payload is packed, stripped and framed. With a
        signing key the incompat flag is 0x01 and the encoder's signer seals each frame."""
        st = self.nav.st
        enc = self.enc
        tb = int(t * 1000 + 0.5) & 0xFFFFFFFF
        out = b""
        seq = enc.seq
        n = 0
        sysid, comp = self.sysid, self.compid
        signer = enc.signer
        fl = 0 if signer is None else 1  # MAVLINK_IFLAG_SIGNED
        if g:
            c, s = self._cos_h, self._sin_h
            vx, vy = st.vx, st.vy
            vn = int((vy * c - vx * s) * 100)
            ve = int((vx * c + vy * s) * 100)
            vd = int(-st.vz * 100)
            if not (-32768 <= vn <= 32767 and -32768 <= ve <= 32767 and -32768 <= vd <= 32767):
                vn, ve, vd = _i16(vn), _i16(ve), _i16(vd)
            hdg = int((st.yaw + self._heading) * 5729.5779513082325) % 36000
            alt = st.alt if -1e6 < st.alt < 1e6 else max(-1e6, min(1e6, st.alt))
            vals = (tb, round(lat * 1e7), round(lon * 1e7),
                    int((self.opts.home_amsl + alt) * 1000), int(alt * 1000), vn, ve, vd, hdg)
            if hdg >= 256:
                fr = _GPI_FULL(0xFD, 28, fl, 0, seq, sysid, comp, _GPI, 0, *vals)
            else:
                pl = _GPI_PACK(*vals).rstrip(b"\x00") or b"\x00"
                fr = _HDR(0xFD, len(pl), fl, 0, seq, sysid, comp, _GPI, 0) + pl
            if signer is None:
                out = fr + _mcrf4xx(_GPI_X, _mcrf4xx(fr[1:], 0xFFFF)).to_bytes(2, "little")
            else:
                out = signer.seal(fr, _GPI_X)
            seq = (seq + 1) & 0xFF
            n = 1
        if a:
            yaw = (st.yaw + self._heading + math.pi) % (2 * math.pi) - math.pi
            yr = st.yaw_rate
            # a float32's top byte is zero only below ~1e-37: then MAVLink 2 truncates
            if abs(yr) > 1e-30:
                fr = _ATT_FULL(0xFD, 28, fl, 0, seq, sysid, comp, _ATT, 0, tb, st.roll, 0.0, yaw,
                               0.0, 0.0, yr)
            elif abs(yaw) > 1e-30:  # straight flight: payload ends with yaw (16 bytes)
                fr = _ATT_16(0xFD, 16, fl, 0, seq, sysid, comp, _ATT, 0, tb, st.roll, 0.0, yaw)
            else:
                pl = _ATT_PACK(tb, st.roll, 0.0, yaw, 0.0, 0.0, 0.0).rstrip(b"\x00") or b"\x00"
                fr = _HDR(0xFD, len(pl), fl, 0, seq, sysid, comp, _ATT, 0) + pl
            if signer is None:
                out += fr + _mcrf4xx(_ATT_X, _mcrf4xx(fr[1:], 0xFFFF)).to_bytes(2, "little")
            else:
                out += signer.seal(fr, _ATT_X)
            seq = (seq + 1) & 0xFF
            n += 1
        enc.seq = seq
        if self._cur_len + len(out) > MAX_DATAGRAM and self._cur:
            self._dgrams.append(b"".join(self._cur))
            self._cur, self._cur_len = [], 0
        self._cur.append(out)
        self._cur_len += len(out)
        self.stats.tx_messages += n

    def latlon_fast(self) -> tuple[float, float]:
        """lat/lon of the current position from a local affine fit of the grid projection,
        refitted whenever the vehicle is more than 200 m from the fit's centre (error well
        under 1 cm: the projection is smooth on that scale), instead of a pyproj call per
        step."""
        st = self.nav.st
        ref = self._ll_ref
        if ref is None or abs(st.x - ref[0]) > 200.0 or abs(st.y - ref[1]) > 200.0:
            ref = self._fit_latlon(st.x, st.y)
        dx, dy = st.x - ref[0], st.y - ref[1]
        return ref[2] + ref[4] * dx + ref[5] * dy, ref[3] + ref[6] * dx + ref[7] * dy

    def _fit_latlon(self, x: float, y: float) -> tuple[float, ...]:
        s = self.scenario.grid.cell_size_m
        h = 1.0  # metres
        us = np.array([x, x + h, x - h, x, x]) / s
        vs = np.array([y, y, y, y + h, y - h]) / s
        lat, lon = self.georef.grid_to_latlon(us, vs)
        ref = (x, y, float(lat[0]), float(lon[0]),
               float(lat[1] - lat[2]) / (2 * h), float(lat[3] - lat[4]) / (2 * h),
               float(lon[1] - lon[2]) / (2 * h), float(lon[3] - lon[4]) / (2 * h))
        self._ll_ref = ref
        return ref

    def _telemetry_frames(self, mid: int, lat: float, lon: float) -> list[bytes]:
        st, nav = self.nav.st, self.nav
        tb = int(self.t * 1000) & 0xFFFFFFFF
        if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            ve = st.vx * self._cos_h + st.vy * self._sin_h
            vn = -st.vx * self._sin_h + st.vy * self._cos_h
            hdg = int(math.degrees(st.yaw + self._heading) * 100) % 36000
            return [self.enc.pack_values(
                M.MAVLink_global_position_int_message, tb, int(round(lat * 1e7)),
                int(round(lon * 1e7)), int((self.opts.home_amsl + st.alt) * 1000),
                int(st.alt * 1000), _i16(vn * 100), _i16(ve * 100), _i16(-st.vz * 100), hdg)]
        if mid == M.MAVLINK_MSG_ID_ATTITUDE:
            yaw = (st.yaw + self._heading + math.pi) % (2 * math.pi) - math.pi
            return [self.enc.pack_values(M.MAVLink_attitude_message, tb, st.roll, 0.0, yaw,
                                         0.0, 0.0, st.yaw_rate)]
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return [self.enc.pack_msg(self.ap.sys_status())]
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return [self.enc.pack_values(M.MAVLink_extended_sys_state_message, 0,
                                         nav.landed_state())]
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return [self.enc.pack_msg(self.home_position())]
        m = self.ap.stream_message(mid)
        return [] if m is None else [self.enc.pack_msg(m)]

    def status(self) -> str:
        nav = self.nav
        if not self.alive:
            return f"{self.sysid}:SHOT"
        mode = {SUB_MISSION: "MIS", SUB_LOITER: "HLD", SUB_RTL: "RTL", SUB_LAND: "LND"}.get(
            nav.sub, "TKO" if nav.sub == 2 else "RDY")
        state = "done" if nav.complete else f"{nav.current}/{len(nav.items)}"
        return f"{self.sysid}:{mode}{'*' if nav.armed else ''} {state}"


_HDR = struct.Struct("<BBBBBBBHB").pack  # magic, len, flags x2, seq, sys, comp, id (3 bytes)
_GPI_FULL = struct.Struct(
    "<BBBBBBBHB" + M.MAVLink_global_position_int_message.unpacker.format[1:]).pack
_ATT_FULL = struct.Struct("<BBBBBBBHB" + M.MAVLink_attitude_message.unpacker.format[1:]).pack
_ATT_16 = struct.Struct("<BBBBBBBHBIfff").pack
_GPI_X = bytes((M.MAVLink_global_position_int_message.crc_extra,))
_GPI_PACK = M.MAVLink_global_position_int_message.unpacker.pack
_ATT_X = bytes((M.MAVLink_attitude_message.crc_extra,))
_ATT_PACK = M.MAVLink_attitude_message.unpacker.pack


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(v)))
