"""ArduCopter's personality: what a mission loop sees of an ArduCopter 4.x vehicle.

- HEARTBEAT: MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_QUADROTOR, base_mode custom | stabilize |
  manual input | guided (in the navigation modes) | armed, custom_mode = the copter mode
  number (STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4, LOITER 5, RTL 6, LAND 9, POSHOLD 16,
  BRAKE 17, SMART_RTL 21); it boots in STABILIZE.
- Pre-arm health: for `VehicleOptions.ready_after_s` simulated seconds after boot there is
  no GPS fix (GPS_RAW_INT fix_type NO_FIX) and SYS_STATUS reports GPS and AHRS unhealthy;
  the modes that need a position are refused ("Mode change to GUIDED failed: requires
  position") and so are mission uploads (NO_SPACE). The pre-arm check bit is that of the
  current mode: in STABILIZE / ALT_HOLD it turns healthy half-way through the boot (no
  position needed), so it alone does not mean "ready to fly a mission": set GUIDED, then
  wait for the bit. Arming with the checks failing: COMMAND_ACK FAILED, "PreArm: ...".
  system_status STANDBY on the ground, ACTIVE in the air.
- Arming only in STABILIZE, ALT_HOLD, GUIDED, LOITER, POSHOLD ("Arm: Mode not armable");
  armed on the ground without taking off it disarms after 10 s (DISARM_DELAY).
- GUIDED + arm + MAV_CMD_MISSION_START starts the mission (AUTO); AUTO needs a mission and,
  armed on the ground, NAV_TAKEOFF as its first item ("Auto: Missing Takeoff Cmd"). Modes
  change with MAV_CMD_DO_SET_MODE (param1 base mode with the custom flag, param2 mode) and
  SET_MODE (answered with a COMMAND_ACK whose command is SET_MODE's message id, as
  ArduPilot does). NAV_TAKEOFF as a command takes off in GUIDED.
- The mission: seq 0 is home; the first real item is 1; a mission uploaded while flying in
  AUTO does not pause it: the index is kept and, in the WP submode (flying a waypoint or
  a loiter; not during NAV_TAKEOFF, NAV_LAND or the hold after the end), the item there is
  restarted from the new mission ("Auto mission changed, restarted command") until
  MAV_CMD_DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT names the item to fly to (flown at
  once, from where the vehicle is). MISSION_CURRENT: seq of the nav item (0 before the
  mission ran; 1 once the LAND disarm resets it), total without home, mission_state
  (never PAUSED: a stopped mission is NOT_STARTED), mission_mode 1 in AUTO, ids 0.
  MISSION_ITEM_REACHED once per item completed in AUTO (takeoff, waypoints, DO_ items),
  none for NAV_LAND (the copter lands and disarms, "Disarming motors"; its MISSION_CURRENT
  stays ACTIVE, never COMPLETE).

Not reproduced: RC, manual flight, EKF failsafes, terrain, rally points, DO_JUMP counters,
the exact timing of ArduPilot's boot.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from mavlink_bridge.dialect import mavlink
from mission_planner.autopilot_storage import stored_item
from mission_planner.mission_items import MissionItem
from sitl.ardupilot_mission import ArduPilotMissionServer, mission_crc
from sitl.mission_server import FENCE, MISSION, Plan
from sitl.navigator import (
    MAIN_AUTO,
    MS_ACTIVE,
    MS_COMPLETE,
    MS_NO_MISSION,
    MS_NOT_STARTED,
    SUB_LAND,
    SUB_LOITER,
    SUB_MISSION,
    SUB_RTL,
    SUB_TAKEOFF,
)
from sitl.params import INT8, INT16, INT32, REAL32, Param
from sitl.personality import (
    FORCE_MAGIC,
    HEARTBEAT_MAVLINK_VERSION,
    R_ACCEPTED,
    R_DENIED,
    R_FAILED,
    R_UNSUPPORTED,
    SENSORS_BITS,
    Handler,
    Personality,
    as_int,
)

if TYPE_CHECKING:
    from sitl.vehicle import Vehicle

__all__ = ["ArduCopter", "AUTO", "GUIDED", "LAND", "LOITER", "RTL", "STABILIZE"]

M = mavlink

# ArduCopter flight modes (ArduCopter/mode.h Mode::Number)
STABILIZE, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, LAND = 0, 2, 3, 4, 5, 6, 9
POSHOLD, BRAKE, SMART_RTL = 16, 17, 21
MODE_NAMES = {STABILIZE: "STABILIZE", ALT_HOLD: "ALT_HOLD", AUTO: "AUTO", GUIDED: "GUIDED",
              LOITER: "LOITER", RTL: "RTL", LAND: "LAND", POSHOLD: "POSHOLD", BRAKE: "BRAKE",
              SMART_RTL: "SMART_RTL"}
HOLD_MODES = frozenset({STABILIZE, ALT_HOLD, GUIDED, LOITER, POSHOLD, BRAKE})
ARMABLE_MODES = frozenset({STABILIZE, ALT_HOLD, GUIDED, LOITER, POSHOLD})
NEEDS_POSITION = frozenset({AUTO, GUIDED, LOITER, RTL, POSHOLD, BRAKE, SMART_RTL})
GUIDED_FLAG_MODES = frozenset({AUTO, GUIDED, LOITER, RTL, POSHOLD, BRAKE, SMART_RTL})

ARM_MAGIC = 2989      # COMPONENT_ARM_DISARM param2: arm without the pre-arm checks;
                      # FORCE_MAGIC too, and it disarms even in flight
PREARM_REPEAT_S = 30.0
DISARM_DELAY_S = 10.0
MAV_CMD_NAV_LAST = 95  # commands above are DO_ / CONDITION_ items
FIX_NONE, FIX_3D = M.GPS_FIX_TYPE_NO_FIX, M.GPS_FIX_TYPE_3D_FIX
POSITION_BITS = M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
PREARM_BIT = M.MAV_SYS_STATUS_PREARM_CHECK
WP_SUBMODE_COMMANDS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_SPLINE_WAYPOINT,
                                 M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME})


class ArduCopter(Personality):
    """ArduCopter 4.5 (see the module docstring)."""

    name = "ardupilot"
    mav_autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    reached_repeats = 0
    flight_sw_version = (4 << 24) | (5 << 16) | (7 << 8) | 255  # 4.5.7 official
    extra_streams = {M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0}
    # what ArduCopter 4.5 claims (GCS_MAVLINK_Copter::capabilities) of what is simulated:
    # no PARAM_ENCODE_BYTEWISE, parameter values are cast
    capabilities = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
    param_c_cast = True

    def __init__(self) -> None:
        super().__init__()
        self.mode = STABILIZE
        self.mission_ran = False
        self.stopped = False  # a completed mission whose index was moved: resumes there
        self._armed_on_ground_at: float | None = None
        self._prearm_said = -PREARM_REPEAT_S

    def make_server(self, v: Vehicle) -> ArduPilotMissionServer:
        return ArduPilotMissionServer(
            v.sysid, v.compid, v.send_msg, ready=self.ready, home=self.home_item,
            on_plan=v.on_plan, get_current=self._current_seq,
            on_set_current=self._set_current_message,
            can_clear=lambda: not self._flying_auto(), statustext=v.statustext)

    # ------------------------------------------------------------------ state
    def ready(self) -> bool:
        """GPS fix and EKF ready: `ready_after_s` simulated seconds after boot."""
        v = self.vehicle
        return v.t >= v.opts.ready_after_s

    def prearm_ok(self) -> bool:
        """The pre-arm checks of the current mode pass: position modes need GPS and EKF;
        STABILIZE and ALT_HOLD only the sensors, ready half-way through the boot."""
        v = self.vehicle
        if v.nav.armed or self.ready():
            return True
        return self.mode in (STABILIZE, ALT_HOLD) and v.t >= 0.5 * v.opts.ready_after_s

    def _flying_auto(self) -> bool:
        nav = self.vehicle.nav
        return nav.in_mission_mode() and nav.started and nav.armed

    def custom_mode(self) -> int:
        nav = self.vehicle.nav
        if nav.main == MAIN_AUTO:
            if nav.sub == SUB_MISSION:
                return AUTO
            if nav.sub == SUB_RTL:
                return SMART_RTL if self.mode == SMART_RTL else RTL
            if nav.sub == SUB_LAND:
                return LAND
            if nav.sub == SUB_TAKEOFF:
                return GUIDED
        return self.mode if self.mode in HOLD_MODES else LOITER

    def _current_seq(self) -> int:
        nav = self.vehicle.nav
        return nav.current if (self.mission_ran and nav.items) else 0

    def home_item(self) -> MissionItem:
        v = self.vehicle
        lat, lon = v.home_latlon if self.ready() else (0.0, 0.0)
        return MissionItem(seq=0, frame=M.MAV_FRAME_GLOBAL, command=M.MAV_CMD_NAV_WAYPOINT,
                           current=0, autocontinue=1, param1=0.0, param2=0.0, param3=0.0,
                           param4=0.0, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)),
                           z=v.opts.home_amsl if self.ready() else 0.0)

    # ------------------------------------------------------------------ modes
    def set_mode(self, mode: int) -> bool:
        v = self.vehicle
        nav = v.nav
        if mode not in MODE_NAMES:
            return False
        if mode in NEEDS_POSITION and not self.ready():
            v.statustext(f"Mode change to {MODE_NAMES[mode]} failed: requires position", 3)
            return False
        if mode == AUTO:
            if not self._enter_auto():
                return False
        elif mode in HOLD_MODES:
            if self.custom_mode() != mode or nav.main == MAIN_AUTO and nav.sub != SUB_LOITER:
                nav.hold_here()
        elif mode in (RTL, SMART_RTL):
            nav.set_mode(MAIN_AUTO, SUB_RTL)
        elif mode == LAND:
            nav.set_mode(MAIN_AUTO, SUB_LAND)
        self.mode = mode
        v.current_changed(nav.current)
        return True

    def _enter_auto(self) -> bool:
        v = self.vehicle
        nav = v.nav
        if len(nav.items) <= 1:
            v.statustext("Auto: no mission", 3)
            return False
        if nav.armed and nav.st.on_ground and not self._starts_with_takeoff():
            v.statustext("Auto: Missing Takeoff Cmd", 2)
            return False
        if nav.complete:
            nav.set_current(nav.current if self.stopped else 1)  # else it starts over
        self.stopped = False
        if nav.current == 0:
            nav.set_current(1)
        if not nav.set_mode(MAIN_AUTO, SUB_MISSION):
            return False
        self.mission_ran = self.mission_ran or nav.armed
        return True

    def _starts_with_takeoff(self) -> bool:
        nav = self.vehicle.nav
        start = max(nav.current, 1) if self.mission_ran else 1
        for n in nav.items[start:start + 16]:
            if n.item.command == M.MAV_CMD_NAV_TAKEOFF:
                return True
            if n.item.command != M.MAV_CMD_NAV_DELAY and n.item.command <= MAV_CMD_NAV_LAST:
                return False
        return False

    def set_current(self, seq: int) -> bool:
        """AP_Mission::set_current_cmd: seq 0 means the first real item."""
        nav = self.vehicle.nav
        if len(nav.items) <= 1 or not 0 <= seq < len(nav.items):
            return False
        return nav.set_current(max(seq, 1))

    def _set_current_message(self, seq: int) -> bool:
        """MISSION_SET_CURRENT: no ACK; on success MISSION_CURRENT echoes the seq sent."""
        if not self.set_current(seq):
            return False
        v = self.vehicle
        mc = self.mission_current()
        mc.seq = seq
        v.send_msg(mc)
        return True

    def set_mode_message(self, msg: Any) -> None:
        v = self.vehicle
        result = self._mode_result(int(msg.base_mode), int(msg.custom_mode))
        v.send_msg(M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                 msg.get_srcSystem(), msg.get_srcComponent()))

    def _mode_result(self, base: int, custom: int) -> int:
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return R_UNSUPPORTED
        return R_ACCEPTED if self.set_mode(custom) else R_FAILED

    # ------------------------------------------------------------------ HEARTBEAT, health
    def heartbeat_values(self) -> tuple[int, ...]:
        nav = self.vehicle.nav
        mode = self.custom_mode()
        base = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if mode in GUIDED_FLAG_MODES:
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if nav.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_STANDBY if nav.st.on_ground else M.MAV_STATE_ACTIVE
        return (mode, M.MAV_TYPE_QUADROTOR, self.mav_autopilot, base, status,
                HEARTBEAT_MAVLINK_VERSION)

    def sys_status(self) -> Any:
        health = SENSORS_BITS if self.ready() else SENSORS_BITS & ~POSITION_BITS
        if not self.prearm_ok():
            health &= ~PREARM_BIT
        return M.MAVLink_sys_status_message(SENSORS_BITS, SENSORS_BITS, health, 200, 12600,
                                            -1, 100, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def stream_message(self, mid: int) -> Any | None:
        if mid != M.MAVLINK_MSG_ID_GPS_RAW_INT:
            return None
        v = self.vehicle
        lat, lon = v.latlon()
        fix = self.ready()
        return M.MAVLink_gps_raw_int_message(
            int(v.t * 1e6), FIX_3D if fix else FIX_NONE,
            int(round(lat * 1e7)) if fix else 0, int(round(lon * 1e7)) if fix else 0,
            int((v.opts.home_amsl + v.nav.st.alt) * 1000) if fix else 0,
            121 if fix else 65535, 65535, 0, 65535, 10 if fix else 0)

    def tick(self, t: float) -> None:
        """DISARM_DELAY: armed on the ground without taking off disarms after 10 s; while
        disarmed with failing checks "PreArm: ..." is repeated every 30 s."""
        v = self.vehicle
        nav = v.nav
        if not nav.armed and not self.prearm_ok() and t - self._prearm_said >= PREARM_REPEAT_S:
            self._prearm_said = t
            v.statustext(self._prearm_reason(), 2)
        waiting = (nav.armed and nav.st.on_ground and nav.st.alt <= 0.0
                   and not (nav.main == MAIN_AUTO and nav.sub in (SUB_TAKEOFF, SUB_MISSION)))
        if not waiting:
            self._armed_on_ground_at = None
            return
        if self._armed_on_ground_at is None:
            self._armed_on_ground_at = t
        elif t - self._armed_on_ground_at >= DISARM_DELAY_S:
            nav.arm(False)
            self._armed_on_ground_at = None
            v.statustext("Disarming motors", 6)

    # ------------------------------------------------------------------ commands
    def commands(self) -> dict[int, Handler]:
        return {
            M.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
            M.MAV_CMD_NAV_TAKEOFF: _takeoff,
            M.MAV_CMD_DO_SET_MODE: _set_mode_cmd,
            M.MAV_CMD_MISSION_START: _mission_start,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_current_cmd,
            M.MAV_CMD_NAV_LAND: _mode_cmd(LAND),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _mode_cmd(RTL),
            M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_interval,
        }

    def arm(self, arm: bool, force: bool) -> int:
        v = self.vehicle
        nav = v.nav
        if not arm:
            return R_ACCEPTED if nav.arm(False, force) else R_FAILED
        if nav.armed:
            return R_ACCEPTED
        if not force:
            if self.custom_mode() not in ARMABLE_MODES:
                v.statustext("Arm: Mode not armable", 2)
                return R_FAILED
            if not self.prearm_ok():
                v.statustext(self._prearm_reason(), 2)
                return R_FAILED
        nav.arm(True)
        return R_ACCEPTED

    def _prearm_reason(self) -> str:
        return ("PreArm: Gyros inconsistent" if self.mode in (STABILIZE, ALT_HOLD)
                else "PreArm: Need Position Estimate")

    def arm_and_start(self) -> bool:
        """GUIDED, arm (forced: the local API does not wait for the boot) and AUTO."""
        self.mode = GUIDED
        self.vehicle.nav.hold_here()
        if self.arm(True, force=True) != R_ACCEPTED or not self._enter_auto():
            return False
        self.mode = AUTO
        return True

    # ------------------------------------------------------------------ mission
    def install_plan(self, plan: Plan, current: int) -> None:
        nav = self.vehicle.nav
        if plan.mission_type == FENCE:
            nav.set_fence(plan.items)
            return
        if plan.mission_type != MISSION:
            return
        params = self.vehicle.params
        params.params[params.index["MIS_TOTAL"]].value = plan.count  # home included
        if self.mission_ran and nav.armed and not nav.st.on_ground:
            # ArduCopter's change detector restarts the running item from the new mission,
            # but only in AUTO's WP submode; in TAKEOFF / LAND / LOITER (and for a mission
            # too short for the index) the running item is finished from its cached copy,
            # then the mission goes on at the next index of the new one
            wp = self._in_wp_submode()
            short = nav.current >= len(plan.items)
            nav.replace_mission(plan.items, keep_running=short or not (wp or nav.complete))
            if wp:
                self.vehicle.statustext("Auto mission changed but failed to restart command"
                                        if short else "Auto mission changed, restarted command",
                                        M.MAV_SEVERITY_CRITICAL)
        else:
            nav.set_mission(plan.items, 1 if len(plan.items) > 1 else 0)
        self.vehicle.current_changed(nav.current)

    def _in_wp_submode(self) -> bool:
        """AUTO running a mission item flown as ModeAuto's WP submode: a waypoint (spline
        too) or a timed / unlimited loiter. Not NAV_TAKEOFF (TAKEOFF), not NAV_LAND (LAND;
        ArduCopter flies to a LAND's own position in WP first, but mavplan's missions land
        at the last waypoint), not a completed mission (LOITER)."""
        nav = self.vehicle.nav
        if not (nav.in_mission_mode() and nav.started) or nav.complete:
            return False
        if not 0 < nav.current < len(nav.items):
            return False
        return nav.items[nav.current].item.command in WP_SUBMODE_COMMANDS

    def stored(self, items: list[MissionItem], mission_type: int) -> Plan:
        if mission_type == MISSION:
            items = [stored_item(it, "ardupilot") for it in items]
        return Plan(mission_type, tuple(items), mission_crc(tuple(items))
                    if mission_type == MISSION else 0)

    def mission_current(self) -> Any:
        v = self.vehicle
        nav, plan = v.nav, v.server.plans[MISSION]
        total = max(plan.count - 1, 0)
        seq = self._current_seq()
        if total == 0:
            state = MS_NO_MISSION
        elif self.stopped:
            state = MS_NOT_STARTED
        elif nav.complete and self.mission_ran and self._ends_with_land():
            # the LAND item runs until the disarm, which resets the mission: restarted at
            # item 1; never COMPLETE
            state, seq = MS_ACTIVE, (seq if nav.armed else 1)
        elif nav.complete and self.mission_ran:
            state = MS_COMPLETE
        elif nav.in_mission_mode() and nav.started:
            state = MS_ACTIVE
        else:
            state = MS_NOT_STARTED  # stopped: ArduPilot never reports PAUSED
        return M.MAVLink_mission_current_message(
            seq, total, state, 1 if self.custom_mode() == AUTO else 0,
            0, 0, 0)  # ArduPilot 4.5 leaves mission_id / fence_id / rally_points_id 0

    def _ends_with_land(self) -> bool:
        nav = self.vehicle.nav
        return bool(nav.items) and nav.items[-1].item.command == M.MAV_CMD_NAV_LAND

    def nav_text(self, text: str, severity: int) -> None:
        if text.startswith("Disarmed by auto disarm"):
            text = "Disarming motors"  # ArduCopter disarms from the LAND verify
        self.vehicle.statustext(text, severity)

    def reports_reached(self, seq: int) -> bool:
        nav = self.vehicle.nav
        if not 0 < seq < len(nav.items):
            return False
        return nav.items[seq].item.command != M.MAV_CMD_NAV_LAND

    # ------------------------------------------------------------------ parameters
    def params(self) -> list[Param]:
        """With ArduCopter 4.5's names and types (AP_Int8 / AP_Int16 / AP_Int32 / AP_Float,
        ArduCopter/Parameters.h)."""
        v = self.vehicle
        nav = v.nav
        return [
            Param("SYSID_THISMAV", INT16, v.sysid, v.sysid, v.sysid),
            Param("FRAME_CLASS", INT8, 1, 1, 1),
            Param("WPNAV_SPEED", REAL32, nav.cruise * 100.0, 10.0, 2000.0),
            Param("WPNAV_RADIUS", REAL32, nav.model.p.acc_radius * 100.0, 5.0, 1000.0),
            Param("DISARM_DELAY", INT8, DISARM_DELAY_S, 0, 127),
            Param("MIS_TOTAL", INT16, 0, 0, 32766),
            # served with ArduCopter 4.5's defaults; the simulation does not use them
            Param("WPNAV_SPEED_UP", REAL32, 250.0, 10.0, 1000.0),
            Param("WPNAV_SPEED_DN", REAL32, 150.0, 10.0, 500.0),
            Param("WPNAV_ACCEL", REAL32, 250.0, 50.0, 500.0),
            Param("LAND_SPEED", INT16, 50, 30, 200),
            Param("RTL_ALT", INT32, 1500, 200, 300000),
            Param("ARMING_CHECK", INT32, 1, 0, 0x7FFFFFFF),
            Param("AUTO_OPTIONS", INT32, 0, 0, 0x7FFFFFFF),
            Param("MIS_OPTIONS", INT16, 0, 0, 0x7FFF),
            Param("WP_YAW_BEHAVIOR", INT8, 2, 0, 3),
        ]

    def param_changed(self, name: str, value: float) -> None:
        nav = self.vehicle.nav
        if name == "WPNAV_SPEED":
            nav.cruise = value / 100.0
        elif name == "WPNAV_RADIUS":
            nav.model.p = replace(nav.model.p, acc_radius=value / 100.0)


def _ap(v: Vehicle) -> ArduCopter:
    ap = v.ap
    assert isinstance(ap, ArduCopter)
    return ap


def _arm(v: Vehicle, p: list[float], out: list[Any]) -> int:
    if p[0] not in (0.0, 1.0):
        return R_UNSUPPORTED
    arm = p[0] == 1.0
    return _ap(v).arm(arm, p[1] == FORCE_MAGIC or (arm and p[1] == ARM_MAGIC))


def _set_interval(v: Vehicle, p: list[float], out: list[Any]) -> int:
    """ArduPilot: intervals under 1 ms or over 60 s FAILED, unknown messages DENIED."""
    us = p[1]
    if math.isfinite(us) and (0 < us < 1000 or us > 60e6):
        return R_FAILED
    result = v.common_command(M.MAV_CMD_SET_MESSAGE_INTERVAL, p, out)
    return R_DENIED if result == R_UNSUPPORTED else result


def _takeoff(v: Vehicle, p: list[float], out: list[Any]) -> int:
    ap = _ap(v)
    nav = v.nav
    if ap.custom_mode() != GUIDED or not nav.armed or not nav.st.on_ground:
        return R_FAILED
    alt = p[6] if math.isfinite(p[6]) and 0 < p[6] <= 10000 else math.nan
    return R_ACCEPTED if nav.takeoff(alt) else R_FAILED


def _set_mode_cmd(v: Vehicle, p: list[float], out: list[Any]) -> int:
    base, custom = as_int(p[0], 0, 255), as_int(p[1], 0, 0xFFFFFFFF)
    if base is None or custom is None:
        return R_FAILED
    return _ap(v)._mode_result(base, custom)


def _mission_start(v: Vehicle, p: list[float], out: list[Any]) -> int:
    ap = _ap(v)
    if not ap.set_mode(AUTO):
        return R_FAILED
    ap.mission_ran = True
    return R_ACCEPTED


def _set_current_cmd(v: Vehicle, p: list[float], out: list[Any]) -> int:
    seq = as_int(p[0], 0, 0xFFFF)
    if seq is None:
        return R_DENIED
    ap = _ap(v)
    nav = v.nav
    if nav.complete and p[1] != 1:
        # from COMPLETE only the index moves; the mission stays stopped (holding) until
        # MISSION_START or a set-current with param2 = 1 (reset and resume)
        if len(nav.items) <= 1 or not 0 <= seq < len(nav.items):
            return R_FAILED
        nav.current = max(seq, 1)
        ap.stopped = True
        v.current_changed(nav.current)
        return R_ACCEPTED
    ap.stopped = False
    return R_ACCEPTED if ap.set_current(seq) else R_FAILED


def _mode_cmd(mode: int) -> Handler:
    def handler(v: Vehicle, p: list[float], out: list[Any]) -> int:
        return R_ACCEPTED if _ap(v).set_mode(mode) else R_FAILED
    return handler
