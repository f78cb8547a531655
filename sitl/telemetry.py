"""A vehicle's telemetry schedule: which stream is due when, in simulated time.

HEARTBEAT at `heartbeat_interval_s`, MISSION_CURRENT at 1 Hz and on change,
MISSION_ITEM_REACHED repeated at 1 Hz (as many times as the personality says), and the
streams at PX4's onboard-link default rates (docs/sitl.md#what-a-vehicle-speaks), changed
by SET_MESSAGE_INTERVAL. GLOBAL_POSITION_INT and ATTITUDE, due nearly every step, take the
inline encoder (sitl/wire.py HotEncoder); the slower streams are only looked at when the
earliest of them is due.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from mavlink_bridge.dialect import mavlink
from sitl.personality import R_ACCEPTED, R_DENIED, R_UNSUPPORTED

if TYPE_CHECKING:
    from sitl.vehicle import Vehicle

__all__ = ["DEFAULT_RATES_HZ", "LatLonFit", "TelemetrySchedule"]

M = mavlink
_GPI = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_ATT = M.MAVLINK_MSG_ID_ATTITUDE
REPEAT_S = 1.0  # MISSION_CURRENT and MISSION_ITEM_REACHED period (PX4)

# PX4 onboard-link default stream rates, Hz (docs/sitl.md#what-a-vehicle-speaks)
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}


class TelemetrySchedule:
    """The streams of one vehicle and when each is next due."""

    def __init__(self, v: Vehicle) -> None:
        self.v = v
        opts = v.opts
        # msgid -> interval (s, simulated; <= 0 disabled), next due time
        self.intervals: dict[int, float] = {}
        self.default_rates = {**DEFAULT_RATES_HZ, **v.ap.extra_streams}
        for mid, hz in self.default_rates.items():
            self.intervals[mid] = self.capped(1.0 / hz) if opts.telemetry else -1.0
        self.due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self._iv_gpi = self.intervals[_GPI]
        self._iv_att = self.intervals[_ATT]
        self._hb_due = 0.0
        self._mc_due = 0.0
        self._reached_seq = -1
        self._reached_left = 0
        self._reached_due = 0.0
        self._next_due = 0.0

    def capped(self, interval: float) -> float:
        cap = self.v.opts.telemetry_cap_hz
        return max(interval, 1.0 / cap) if cap and cap > 0 else interval

    # ------------------------------------------------------------------ changes
    def set_interval(self, mid: int, us: float) -> int:
        """SET_MESSAGE_INTERVAL: us < 0 stops the stream, 0 restores its default rate."""
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT or mid not in self.intervals:
            return R_UNSUPPORTED if mid not in self.intervals else R_DENIED
        if us < 0:
            self.intervals[mid] = -1.0
        elif us == 0:
            self.intervals[mid] = self.capped(1.0 / self.default_rates[mid])
        else:
            self.intervals[mid] = self.capped(us / 1e6)
        t = self.v.t
        self.due[mid] = t
        self._next_due = min(self._next_due, t - 1e-9)
        self._iv_gpi, self._iv_att = self.intervals[_GPI], self.intervals[_ATT]
        return R_ACCEPTED

    def interval_us(self, mid: int) -> int:
        """GET_MESSAGE_INTERVAL's answer: 0 unknown, -1 stopped, else microseconds."""
        iv = self.intervals.get(mid)
        return 0 if iv is None else (-1 if iv <= 0 else min(int(iv * 1e6), 2**31 - 1))

    def mission_current_now(self) -> None:
        """MISSION_CURRENT goes out at the next step (the current item changed)."""
        t = self.v.t
        self._mc_due = t
        self._next_due = min(self._next_due, t - 1e-9)

    def repeat_reached(self, seq: int, repeats: int) -> None:
        """MISSION_ITEM_REACHED(seq) was just sent: send it `repeats` more times at 1 Hz."""
        self._reached_seq, self._reached_left = seq, repeats
        self._reached_due = self.v.t + REPEAT_S
        self._next_due = min(self._next_due, self._reached_due - 1e-9)

    # ------------------------------------------------------------------ emitting
    def emit_due(self, lat: float, lon: float) -> None:
        """Emit every stream due at the vehicle's time (lat/lon of its position given)."""
        v = self.v
        if not v.alive:
            return
        t = v.t
        due = self.due
        iv_g, iv_a = self._iv_gpi, self._iv_att
        g = iv_g > 0 and t >= due[_GPI] - 1e-9
        a = iv_a > 0 and t >= due[_ATT] - 1e-9
        if g or a:
            v.out.add(*v.hot.frames(v.nav.st, g, a, lat, lon, t))
            if g:
                nxt = due[_GPI] + iv_g
                due[_GPI] = nxt if nxt > t else t + iv_g
            if a:
                nxt = due[_ATT] + iv_a
                due[_ATT] = nxt if nxt > t else t + iv_a
        if t >= self._next_due:
            self._slow_streams(t)

    def _slow_streams(self, t: float) -> None:
        v = self.v
        if t >= self._hb_due - 1e-9:
            v.out.add(v.enc.pack_values(M.MAVLink_heartbeat_message, *v.ap.heartbeat_values()))
            self._hb_due = max(self._hb_due + v.opts.heartbeat_interval_s, t)
        if t >= self._mc_due - 1e-9:
            v.send_msg(v.ap.mission_current())
            self._mc_due = t + REPEAT_S
        if self._reached_left > 0 and t >= self._reached_due:
            v.send_msg(M.MAVLink_mission_item_reached_message(self._reached_seq))
            self._reached_left -= 1
            self._reached_due = t + REPEAT_S
        due = self.due
        nxt_any = min(self._hb_due, self._mc_due)
        if self._reached_left > 0:
            nxt_any = min(nxt_any, self._reached_due)
        for mid, iv in self.intervals.items():
            if iv <= 0 or mid in (_GPI, _ATT):
                continue
            if t >= due[mid] - 1e-9:
                for f in self.frames_of(mid):
                    v.out.add(f)
                nxt = due[mid] + iv
                due[mid] = nxt if nxt > t else t + iv
            if due[mid] < nxt_any:
                nxt_any = due[mid]
        self._next_due = nxt_any - 1e-9

    def frames_of(self, mid: int) -> list[bytes]:
        """One slow stream's frame (GLOBAL_POSITION_INT and ATTITUDE go through the hot
        encoder, never here)."""
        v = self.v
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return [v.enc.pack_msg(v.ap.sys_status())]
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return [v.enc.pack_values(M.MAVLink_extended_sys_state_message, 0,
                                      v.nav.landed_state())]
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return [v.enc.pack_msg(self.home_position())]
        m = v.ap.stream_message(mid)
        return [] if m is None else [v.enc.pack_msg(m)]

    def heartbeat_now(self) -> None:
        """A HEARTBEAT outside the simulated-time schedule."""
        v = self.v
        if v.alive:
            v.out.add(v.enc.pack_values(M.MAVLink_heartbeat_message, *v.ap.heartbeat_values()))
            v.out.urgent = True

    def status_now(self) -> None:
        """The HEARTBEAT, MISSION_CURRENT and every enabled slow stream (SYS_STATUS,
        GPS_RAW_INT, ...) as they are now, outside the schedule: while lockstep holds time
        no stream comes due, and an agent waiting at step 0 for the fix that the boot
        brought just after the last GPS_RAW_INT would wait for ever. Position and attitude
        are left out: they cannot change while time is held."""
        v = self.v
        if not v.alive:
            return
        self.heartbeat_now()
        v.send_msg(v.ap.mission_current())
        for mid, iv in self.intervals.items():
            if iv > 0 and mid not in (_GPI, _ATT):
                for f in self.frames_of(mid):
                    v.out.add(f)

    # ------------------------------------------------------------------ on request
    def home_position(self) -> Any:
        v = self.v
        lat, lon = v.home_latlon
        return M.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(v.opts.home_amsl * 1000),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(v.t * 1e6))

    def message_for(self, mid: int) -> Any | Callable[[], None] | None:
        """What REQUEST_MESSAGE asks for: a message, a callable that emits the frames at
        send time (the streams), or None if this vehicle has none."""
        v = self.v
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return v.ap.autopilot_version()
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return self.home_position()
        if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return v.ap.mission_current()
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            cm, typ, ap, base, status, ver = v.ap.heartbeat_values()
            return M.MAVLink_heartbeat_message(typ, ap, base, cm, status, ver)
        if mid == M.MAVLINK_MSG_ID_PROTOCOL_VERSION:
            return M.MAVLink_protocol_version_message(200, 100, 200, [0] * 8, [0] * 8)
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return M.MAVLink_extended_sys_state_message(0, v.nav.landed_state())
        if mid in (_GPI, _ATT):
            lat, lon = v.latlon()

            def hot() -> None:
                v.out.add(*v.hot.frames(v.nav.st, mid == _GPI, mid == _ATT, lat, lon, v.t))
                v.out.urgent = True
            return hot
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS or mid in v.ap.extra_streams:
            def slow() -> None:
                for f in self.frames_of(mid):
                    v.out.add(f)
                v.out.urgent = True
            return slow
        return None


class LatLonFit:
    """lat/lon of a grid position from a local affine fit of the grid projection, refitted
    whenever the position is more than REFIT_M from the fit's centre (error well under
    1 cm: the projection is smooth on that scale), instead of a pyproj call per step."""

    REFIT_M = 200.0

    def __init__(self, georef: Any, cell_size_m: float) -> None:
        self.georef = georef
        self.cell = cell_size_m
        self._ref: tuple[float, ...] | None = None

    def at(self, x: float, y: float) -> tuple[float, float]:
        ref = self._ref
        if ref is None or abs(x - ref[0]) > self.REFIT_M or abs(y - ref[1]) > self.REFIT_M:
            ref = self._fit(x, y)
        dx, dy = x - ref[0], y - ref[1]
        return ref[2] + ref[4] * dx + ref[5] * dy, ref[3] + ref[6] * dx + ref[7] * dy

    def _fit(self, x: float, y: float) -> tuple[float, ...]:
        s = self.cell
        h = 1.0  # metres
        us = np.array([x, x + h, x - h, x, x]) / s
        vs = np.array([y, y, y, y + h, y - h]) / s
        lat, lon = self.georef.grid_to_latlon(us, vs)
        ref = (x, y, float(lat[0]), float(lon[0]),
               float(lat[1] - lat[2]) / (2 * h), float(lat[3] - lat[4]) / (2 * h),
               float(lon[1] - lon[2]) / (2 * h), float(lon[3] - lon[4]) / (2 * h))
        self._ref = ref
        return ref

