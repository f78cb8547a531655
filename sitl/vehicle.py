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

The parts, one job each: the framing (sitl/wire.py: `FrameEncoder`, the `HotEncoder` of
GLOBAL_POSITION_INT / ATTITUDE, the `Outbox` of datagrams), the telemetry schedule
(sitl/telemetry.py), the command table keyed by the dialect's names (sitl/commands.py),
the sensing hooks (sitl/sensing_hooks.py) and the lockstep hooks (sitl/lockstep.py). The
vehicle wires them to the navigator, the mission server, the parameters and its
personality.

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
from dataclasses import dataclass, field, replace
from typing import Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink
from mavlink_bridge.observations import ObservationReceiver
from mission_planner.geodesy import georef_for
from mission_planner.mission_items import MissionItem
from mission_planner.scenario import Scenario, UavSpec
from sitl.commands import COMMANDS, dispatch
from sitl.flight_models import IdealModel, ModelParams, make_model
from sitl.lockstep import VehicleLockstep
from sitl.mission_server import MISSION, Plan
from sitl.navigator import SUB_LAND, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_TAKEOFF, Navigator
from sitl.params import ParamServer
from sitl.personality import Handler, make_personality
from sitl.sensing_hooks import Sensing
from sitl.telemetry import LatLonFit, TelemetrySchedule
from sitl.wire import (
    FrameEncoder,
    FrameSigner,
    HotEncoder,
    Outbox,
    SignatureChecker,
    SigningCounts,
    SigningParser,
)

log = logging.getLogger(__name__)

M = mavlink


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
    adaptive_retry: bool = True   # re-request after an RTO of at most retry_s (False: PX4)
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
        self.mav_type = M.MAV_TYPE_FIXED_WING if opts.model == "plane" else M.MAV_TYPE_QUADROTOR
        self.stats = VehicleStats()
        key = opts.signing_key
        self.enc = FrameEncoder(sysid, self.compid, None if key is None else
                                FrameSigner(key, opts.signing_link_id))
        self.hot = HotEncoder(self.enc, math.radians(scenario.grid.heading_deg),
                              opts.home_amsl)
        self.out = Outbox(self.stats)
        self._checker = None if key is None else SignatureChecker(key, self.stats.signing)
        self._parser = self._new_parser()
        self.alive = True
        self.shot_at: tuple[int, int] | None = None
        self.t = 0.0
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
        self._commands: dict[int, Handler] = {**COMMANDS, **self.ap.commands()}
        self.sensing = Sensing(self)
        self.obs_rx = ObservationReceiver(grid_size=(scenario.grid.nx, scenario.grid.ny))
        self.streams = TelemetrySchedule(self)
        self.lockstep = VehicleLockstep(self)
        self._latlon_fit = LatLonFit(self.georef, s)

    # ------------------------------------------------------------------ output
    def send_msg(self, msg: Any) -> None:
        if self.alive:
            self.out.add(self.enc.pack_msg(msg))
            self.out.urgent = True

    def take_datagrams(self) -> list[bytes]:
        """What to send now (a vehicle shot down sends only lockstep STEPs)."""
        return self.out.take(silent=not self.alive)

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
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
            dispatch(self, self._commands, msg)
        elif mid == M.MAVLINK_MSG_ID_TUNNEL:
            self.stats.tunnel_rx += 1
            if msg.payload_type == ls.PAYLOAD_TYPE_LOCKSTEP:
                self.lockstep.handle(msg)
                return
            before = self.obs_rx.stats.malformed
            self.obs_rx.handle_message(msg)
            self.stats.tunnel_malformed += self.obs_rx.stats.malformed - before
        elif mid == M.MAVLINK_MSG_ID_SET_MODE and msg.target_system == self.sysid:
            self.ap.set_mode_message(msg)

    def common_command(self, cmd: int, p: list[float], out: list[Any]) -> int:
        """The vehicle's own handling of `cmd`, for a personality that wraps it."""
        return COMMANDS[cmd](self, p, out)

    # ------------------------------------------------------------------ position
    def latlon(self) -> tuple[float, float]:
        s = self.scenario.grid.cell_size_m
        lat, lon = self.georef.grid_to_latlon(self.nav.st.x / s, self.nav.st.y / s)
        return float(lat), float(lon)

    def latlon_fast(self) -> tuple[float, float]:
        """lat/lon of the current position from a local fit (sitl/telemetry.py LatLonFit)."""
        st = self.nav.st
        return self._latlon_fit.at(st.x, st.y)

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
        self.streams.mission_current_now()

    def _on_reached(self, seq: int, now: float) -> None:
        if seq == self.nav.last_waypoint_seq and self.nav.started:
            self.sensing.sense_goal(seq, now)
        if not self.ap.reports_reached(seq):
            return
        self.send_msg(M.MAVLink_mission_item_reached_message(seq))
        self.streams.repeat_reached(seq, self.ap.reached_repeats)

    def shot_down(self, cell: tuple[int, int]) -> None:
        """Lethal mode: the vehicle is lost over `cell` and goes silent at once."""
        self.alive = False
        self.shot_at = cell
        self.out.drop()

    # ------------------------------------------------------------------ simulation
    def step(self, t: float, dt: float, proto_now: float) -> None:
        """Advance physics from t to t + dt (simulated), then run protocol timers."""
        if not self.alive:
            return
        if self.server.busy:
            self.server.tick(proto_now)
        self.nav.step(t, dt, self.sensing.sense)
        self.t = t + dt
        self.ap.tick(self.t)

    def status(self) -> str:
        nav = self.nav
        if not self.alive:
            return f"{self.sysid}:SHOT"
        mode = {SUB_MISSION: "MIS", SUB_LOITER: "HLD", SUB_RTL: "RTL", SUB_LAND: "LND"}.get(
            nav.sub, "TKO" if nav.sub == SUB_TAKEOFF else "RDY")
        state = "done" if nav.complete else f"{nav.current}/{len(nav.items)}"
        return f"{self.sysid}:{mode}{'*' if nav.armed else ''} {state}"
