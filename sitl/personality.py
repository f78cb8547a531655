"""What makes a simulated vehicle a PX4 or an ArduPilot one: its autopilot "personality".

The vehicle (sitl/vehicle.py) owns sockets-free plumbing: framing, telemetry, sensing,
lockstep. Everything a mission loop sees differently between autopilot families lives
behind this small interface, selected per vehicle: HEARTBEAT fields and custom modes,
mode changes (SET_MODE, MAV_CMD_DO_SET_MODE), arming rules and pre-arm health
(SYS_STATUS, GPS_RAW_INT), the commands whose handling differs, the flavour of the
mission server, how an uploaded plan is installed, MISSION_CURRENT, which items report
MISSION_ITEM_REACHED, and the parameters served.

`Px4` is PX4's behaviour (docs/sitl.md); sitl/ardupilot.py has ArduCopter's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from mavlink_bridge.dialect import mavlink
from mission_planner.mission_items import MissionItem
from sitl.mission_server import FENCE, MISSION, RALLY, MissionServer, Plan
from sitl.navigator import MAIN_AUTO, SUB_LAND, SUB_MISSION, SUB_RTL
from sitl.params import GF_ACTIONS, INT32, REAL32, Param
from sitl.wire import plan_crc32

if TYPE_CHECKING:
    from sitl.vehicle import Vehicle

__all__ = ["AUTOPILOT_NAMES", "Handler", "Personality", "Px4", "as_int", "land_command",
           "make_personality", "rtl_command"]

M = mavlink
AUTOPILOT_NAMES = ("px4", "ardupilot")

# MAV_RESULT
R_ACCEPTED = M.MAV_RESULT_ACCEPTED
R_TEMP_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
R_DENIED = M.MAV_RESULT_DENIED
R_UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
R_FAILED = M.MAV_RESULT_FAILED
# MAV_CMD_COMPONENT_ARM_DISARM param2: arm or disarm even when the checks refuse (mavlink.io)
FORCE_MAGIC = 21196
HEARTBEAT_MAVLINK_VERSION = 3  # HEARTBEAT.mavlink_version, fixed by the protocol

# MISSION_FLOAT | PARAM_FLOAT | MISSION_INT | COMMAND_INT | PARAM_ENCODE_BYTEWISE | MAVLINK2 |
# MISSION_FENCE | MISSION_RALLY (docs/protocol.md)
CAPABILITIES = 1 | 2 | 4 | 8 | 16 | 8192 | 16384 | 32768
# gyro, accel, mag, baro, GPS, AHRS, and the pre-arm check bit MAVSDK reads as "armable"
SENSORS_BITS = 1 | 2 | 4 | 8 | 32 | 0x200000 | 0x10000000

Handler = Callable[["Vehicle", list[float], list[Any]], int]


def as_int(v: float, lo: int, hi: int) -> int | None:
    """A command parameter as an integer in [lo, hi], or None (NaN, inf, out of range)."""
    if not math.isfinite(v) or v != int(v) or not lo <= v <= hi:
        return None
    return int(v)


class Personality:
    """The interface; one instance per vehicle, bound to it by `attach`."""

    name = ""
    mav_autopilot = 0
    reached_repeats = 10  # MISSION_ITEM_REACHED re-sent this many times at 1 Hz
    flight_sw_version = 0
    extra_streams: dict[int, float] = {}  # msgid -> default Hz, beyond the common ones
    capabilities = CAPABILITIES             # AUTOPILOT_VERSION.capabilities
    param_c_cast = False                    # PARAM_VALUE carries integers cast, not bytewise

    def __init__(self) -> None:
        self.v: Vehicle | None = None

    @property
    def vehicle(self) -> Vehicle:
        assert self.v is not None, "personality not attached"
        return self.v

    def attach(self, v: Vehicle) -> None:
        self.v = v

    # what every personality provides
    def make_server(self, v: Vehicle) -> Any:
        raise NotImplementedError

    def heartbeat_values(self) -> tuple[int, ...]:
        """(custom_mode, type, autopilot, base_mode, system_status, mavlink_version)."""
        raise NotImplementedError

    def set_mode_message(self, msg: Any) -> None:
        raise NotImplementedError

    def commands(self) -> dict[int, Handler]:
        """Handlers that replace or add to the vehicle's common ones."""
        return {}

    def params(self) -> list[Param]:
        return []

    def param_changed(self, name: str, value: float) -> None:
        pass

    def install_plan(self, plan: Plan, current: int) -> None:
        raise NotImplementedError

    def stored(self, items: list[MissionItem], mission_type: int) -> Plan:
        """The plan the mission server would hold after uploading `items`."""
        return Plan(mission_type, tuple(items), plan_crc32(items))

    def mission_current(self) -> Any:
        raise NotImplementedError

    def sys_status(self) -> Any:
        return M.MAVLink_sys_status_message(SENSORS_BITS, SENSORS_BITS, SENSORS_BITS, 200,
                                            16200, -1, 0, 0, 0, 0, 0, 0, 100, 0, 0, 0)

    def stream_message(self, mid: int) -> Any | None:
        """A message of one of `extra_streams`."""
        return None

    def reports_reached(self, seq: int) -> bool:
        return True

    def tick(self, t: float) -> None:
        """Once per physics step, at simulated time t."""

    def nav_text(self, text: str, severity: int) -> None:
        """A STATUSTEXT of the navigator, in this autopilot's words."""
        self.vehicle.statustext(text, severity)

    def arm_and_start(self) -> bool:
        raise NotImplementedError

    def autopilot_version(self) -> Any:
        return M.MAVLink_autopilot_version_message(
            self.capabilities, self.flight_sw_version, 0, 0, 0, list(b"mavplan\0"), [0] * 8,
            [0] * 8, 0, 0, self.vehicle.sysid, [0] * 18)


class Px4(Personality):
    """PX4 1.15: MAV_AUTOPILOT_PX4, main/sub custom modes, AUTO.MISSION."""

    name = "px4"
    mav_autopilot = M.MAV_AUTOPILOT_PX4
    flight_sw_version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # 1.15.0 official

    def make_server(self, v: Vehicle) -> MissionServer:
        return MissionServer(v.sysid, v.compid, v.send_msg, retry_s=v.opts.retry_s,
                             adaptive_retry=v.opts.adaptive_retry,
                             timeout_s=v.opts.timeout_s, on_plan=v.on_plan,
                             get_current=lambda: v.nav.current,
                             on_set_current=v.nav.set_current, statustext=v.statustext)

    def heartbeat_values(self) -> tuple[int, ...]:
        v = self.vehicle
        nav = v.nav
        base = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
                | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                | (M.MAV_MODE_FLAG_SAFETY_ARMED if nav.armed else 0))
        status = M.MAV_STATE_ACTIVE if nav.armed else M.MAV_STATE_STANDBY
        return (nav.custom_mode(), v.mav_type, self.mav_autopilot, base, status,
                HEARTBEAT_MAVLINK_VERSION)

    def set_mode_message(self, msg: Any) -> None:
        main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
        self.vehicle.nav.set_mode(main, sub)

    def commands(self) -> dict[int, Handler]:
        return {
            M.MAV_CMD_COMPONENT_ARM_DISARM: _px4_arm,
            M.MAV_CMD_NAV_TAKEOFF: _px4_takeoff,
            M.MAV_CMD_DO_SET_MODE: _px4_set_mode,
            M.MAV_CMD_MISSION_START: _px4_mission_start,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: _px4_set_current,
        }

    def params(self) -> list[Param]:
        v = self.vehicle
        nav = v.nav
        gf = GF_ACTIONS.get(nav.fence_action, 2)
        return [
            Param("MAV_SYS_ID", INT32, v.sysid, v.sysid, v.sysid),
            Param("MAV_TYPE", INT32, v.mav_type, v.mav_type, v.mav_type),
            Param("MIS_TAKEOFF_ALT", REAL32, nav.takeoff_alt_default, 0.0, 10000.0),
            Param("NAV_ACC_RAD", REAL32, nav.model.p.acc_radius, 0.05, 200.0),
            Param("GF_ACTION", INT32, gf, 0, 5),
            Param("COM_DISARM_LAND", REAL32, nav.disarm_after_land_s, -1.0, 20.0),
            Param("MPC_XY_CRUISE", REAL32, nav.cruise, 0.1, 300.0),
        ]

    def param_changed(self, name: str, value: float) -> None:
        nav = self.vehicle.nav
        if name == "MIS_TAKEOFF_ALT":
            nav.takeoff_alt_default = value
        elif name == "NAV_ACC_RAD":
            nav.model.p = replace(nav.model.p, acc_radius=value)
        elif name == "GF_ACTION":  # 1 warning / 4 terminate: no flight action here
            nav.fence_action = {0: "none", 1: "none", 2: "hold", 3: "rtl", 4: "land",
                                5: "land"}[int(value)]
        elif name == "COM_DISARM_LAND":
            nav.disarm_after_land_s = value
        elif name == "MPC_XY_CRUISE":
            nav.cruise = value

    def install_plan(self, plan: Plan, current: int) -> None:
        nav = self.vehicle.nav
        if plan.mission_type == MISSION:
            nav.set_mission(plan.items, current)
        elif plan.mission_type == FENCE:
            nav.set_fence(plan.items)

    def mission_current(self) -> Any:
        v = self.vehicle
        nav, plans = v.nav, v.server.plans
        total = plans[MISSION].count or 0xFFFF
        return M.MAVLink_mission_current_message(
            nav.current if nav.items else 0, total, nav.mission_state(), nav.mission_mode_flag(),
            plans[MISSION].crc, plans[FENCE].crc, plans[RALLY].crc)

    def arm_and_start(self) -> bool:
        nav = self.vehicle.nav
        return nav.arm(True) and nav.set_mode(MAIN_AUTO, SUB_MISSION)


def _px4_arm(v: Vehicle, p: list[float], out: list[Any]) -> int:
    force = p[1] == FORCE_MAGIC
    if p[0] not in (0.0, 1.0):
        return R_DENIED
    return R_ACCEPTED if v.nav.arm(p[0] == 1.0, force) else R_DENIED


def _px4_takeoff(v: Vehicle, p: list[float], out: list[Any]) -> int:
    alt = p[6] if math.isfinite(p[6]) and 0 < p[6] <= 10000 else math.nan
    return R_ACCEPTED if v.nav.takeoff(alt) else R_TEMP_REJECTED


def _px4_set_mode(v: Vehicle, p: list[float], out: list[Any]) -> int:
    base, main, sub = (as_int(x, 0, 255) for x in p[:3])
    if base is None or main is None or sub is None:
        return R_DENIED
    if not base & 1:
        return R_UNSUPPORTED  # only custom modes, as PX4
    ok = v.nav.set_mode(main, sub)
    if ok:
        v.current_changed(v.nav.current)
    return R_ACCEPTED if ok else R_DENIED


def _px4_mission_start(v: Vehicle, p: list[float], out: list[Any]) -> int:
    if not v.nav.items:
        return R_DENIED
    first = as_int(p[0], 0, 0xFFFF) or 0
    if 0 < first < len(v.nav.items):
        v.nav.set_current(first)
    return R_ACCEPTED if v.nav.set_mode(MAIN_AUTO, SUB_MISSION) else R_DENIED


def _px4_set_current(v: Vehicle, p: list[float], out: list[Any]) -> int:
    seq_ = as_int(p[0], -1, 0xFFFF)
    seq = -1 if seq_ is None else seq_
    if seq == -1:
        seq = v.nav.current
    if not v.nav.items:
        return R_DENIED
    return R_ACCEPTED if v.nav.set_current(seq) else R_DENIED


def land_command(v: Vehicle, p: list[float], out: list[Any]) -> int:
    v.nav.set_mode(MAIN_AUTO, SUB_LAND)
    return R_ACCEPTED


def rtl_command(v: Vehicle, p: list[float], out: list[Any]) -> int:
    v.nav.set_mode(MAIN_AUTO, SUB_RTL)
    return R_ACCEPTED


def make_personality(name: str) -> Personality:
    """A fresh personality for one vehicle: "px4" or "ardupilot".

    Raises
    ------
    ValueError
        Unknown name.
    """
    if name == "px4":
        return Px4()
    if name == "ardupilot":
        from sitl.ardupilot import ArduCopter

        return ArduCopter()
    raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOT_NAMES)}, got {name!r}")
