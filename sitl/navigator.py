"""Mission execution and flight modes of one simulated PX4 vehicle (PX4's navigator + commander).

Works in the grid frame (metres) of sitl/flight_models.py. It keeps PX4's notions:
arming, main/sub custom modes (docs/sitl.md#what-a-vehicle-speaks), the active mission with its
current item, mission state (MISSION_CURRENT.mission_state) and item-reached events, RTL,
land with auto-disarm, and the geofence (mission_type 1 items) with the breach action of
scenario.geofence.action (none | hold | rtl | land), as PX4's GF_ACTION.

Mission items honoured: NAV_TAKEOFF, NAV_WAYPOINT (param1 hold time, param2 acceptance
radius, 0 = model default), NAV_LOITER_UNLIM (never completes, as in PX4), NAV_LOITER_TIME,
NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED (param1 speed type, param2 m/s; -1/-2 keep /
default), other DO_ items complete at once. autocontinue = 0 holds after the item.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mission_planner.geodesy import GridGeoref
from mission_planner.mission_items import MissionItem
from sitl.flight_models import FlightModel, KinState, Setpoint

# PX4 main / sub modes
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO = 1, 2, 3, 4
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6

# MISSION_STATE
MS_UNKNOWN, MS_NO_MISSION, MS_NOT_STARTED, MS_ACTIVE, MS_PAUSED, MS_COMPLETE = range(6)

# MAV_LANDED_STATE
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4

POSITION_FRAMES = (0, 3, 5, 6)
RELATIVE_FRAMES = (3, 6)
TAKEOFF_ALT_DEFAULT = 2.5  # PX4 MIS_TAKEOFF_ALT (SITL rcS)
DISARM_AFTER_LAND_S = 2.0  # PX4 COM_DISARM_LAND


_GOTO = Setpoint("goto")


def custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class NavItem:
    """A mission item with its position converted to the grid frame (metres)."""

    item: MissionItem
    x: float
    y: float
    alt: float
    has_pos: bool


@dataclass
class FenceShape:
    kind: str  # "poly" | "circle"
    inclusion: bool
    pts: np.ndarray  # polygon vertices (n, 2) in grid metres, or the centre (1, 2)
    radius: float = 0.0
    bbox: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def contains(self, x: float, y: float) -> bool:
        if self.kind == "circle":
            cx, cy = self.pts[0]
            return bool((x - cx) ** 2 + (y - cy) ** 2 <= self.radius ** 2)
        x0, y0, x1, y1 = self.bbox
        if x < x0 or x > x1 or y < y0 or y > y1:
            return False
        inside = False
        pts = self.pts
        n = len(pts)
        j = n - 1
        for i in range(n):
            xi, yi = pts[i]
            xj, yj = pts[j]
            if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
                inside = not inside
            j = i
        return inside


class Navigator:
    """Modes, arming, mission progress and the geofence of one vehicle."""

    def __init__(self, model: FlightModel, georef: GridGeoref, home_xy: tuple[float, float],
                 cruise_speed: float, *, home_amsl: float = 0.0, fence_action: str = "hold",
                 on_reached: Callable[[int, float], None] | None = None,
                 on_current: Callable[[int], None] | None = None,
                 on_text: Callable[[str, int], None] | None = None) -> None:
        self.model = model
        self.georef = georef
        self.cell_m = georef.grid.cell_size_m
        self.home = home_xy
        self.home_amsl = home_amsl
        self.cruise = cruise_speed
        self.speed = cruise_speed
        self.fence_action = fence_action
        self.st = KinState(x=home_xy[0], y=home_xy[1])
        self.armed = False
        self.main, self.sub = MAIN_AUTO, SUB_LOITER
        self.items: list[NavItem] = []
        self.current = 0
        self.started = False
        self.complete = False
        self.goal_reached = False
        self.last_waypoint_seq = -1
        self.hold_sp: Setpoint | None = None
        self._wp_key: tuple[int, float] | None = None
        self._wp_sp = Setpoint("idle")
        self._hold_until: float | None = None
        self._landed_at: float | None = None
        self._rtl_phase = 0
        self.fence: list[FenceShape] = []
        self._fence_bbox: tuple[float, float, float, float] | None = None
        self._in_breach = False
        self._fence_tick = 0
        self.breaches = 0
        self.pause_on_event = False
        self.takeoff_alt_default = TAKEOFF_ALT_DEFAULT  # MIS_TAKEOFF_ALT
        self.disarm_after_land_s = DISARM_AFTER_LAND_S  # COM_DISARM_LAND
        self.carry = 0.0  # simulated seconds of the last step not flown yet (lockstep)
        self._cached: tuple[int, NavItem] | None = None  # (index, item the cache hides)
        self._on_reached = on_reached
        self._on_current = on_current
        self._on_text = on_text

    # ------------------------------------------------------------------ conversions
    def _to_grid(self, lat_e7: Sequence[int], lon_e7: Sequence[int]) -> tuple[np.ndarray,
                                                                              np.ndarray]:
        u, v = self.georef.latlon_to_grid(np.asarray(lat_e7, float) / 1e7,
                                          np.asarray(lon_e7, float) / 1e7)
        return np.atleast_1d(u * self.cell_m), np.atleast_1d(v * self.cell_m)

    def _nav_items(self, items: Sequence[MissionItem]) -> list[NavItem]:
        if not items:
            return []
        gx, gy = self._to_grid([it.x for it in items], [it.y for it in items])
        out = []
        for k, it in enumerate(items):
            pos = it.frame in POSITION_FRAMES and it.command not in (20,)
            alt = it.z if it.frame in RELATIVE_FRAMES else it.z - self.home_amsl
            out.append(NavItem(it, float(gx[k]), float(gy[k]), float(alt), pos))
        return out

    # ------------------------------------------------------------------ plans
    def set_mission(self, items: Sequence[MissionItem], current: int) -> None:
        """A new active mission (atomic swap); PX4 keeps the mode, resets progress."""
        self._cached = None
        self.items = self._nav_items(items)
        self._wp_key = None
        self.current = min(max(current, 0), max(len(self.items) - 1, 0))
        self.started = False
        self.complete = False
        self.goal_reached = False
        self._hold_until = None
        self.last_waypoint_seq = max((k for k, n in enumerate(self.items)
                                      if n.item.command == 16), default=-1)
        if self.in_mission_mode() and self.armed and self.items:
            self.started = True
        if self._on_current is not None:
            self._on_current(self.current)

    def replace_mission(self, items: Sequence[MissionItem], keep_running: bool) -> None:
        """New items under a running mission, as ArduPilot's AP_Mission: the index and the
        progress carry over and, with `keep_running`, the item being flown stays cached
        (its target is kept) until it completes or the current item is set."""
        old = self.items[self.current] if (keep_running and self.current < len(self.items)
                                           ) else None
        self._cached = None
        self.items = self._nav_items(items)
        self._wp_key = None
        self.current = min(self.current, max(len(self.items) - 1, 0))
        self.last_waypoint_seq = max((k for k, n in enumerate(self.items)
                                      if n.item.command == 16), default=-1)
        self.goal_reached = self.goal_reached and self.complete
        if old is not None and self.current < len(self.items):
            self._cached = (self.current, self.items[self.current])
            self.items[self.current] = old

    def _uncache(self) -> None:
        if self._cached is not None:
            k, real = self._cached
            self._cached = None
            if k < len(self.items):
                self.items[k] = real
                self._wp_key = None

    def set_fence(self, items: Sequence[MissionItem]) -> None:
        shapes: list[FenceShape] = []
        if items:
            gx, gy = self._to_grid([it.x for it in items], [it.y for it in items])
            k = 0
            while k < len(items):
                it = items[k]
                if it.command in (5001, 5002):
                    n = max(int(it.param1 + 0.5), 1)
                    pts = np.column_stack([gx[k:k + n], gy[k:k + n]])
                    shapes.append(FenceShape("poly", it.command == 5001, pts,
                                             bbox=(float(pts[:, 0].min()), float(pts[:, 1].min()),
                                                   float(pts[:, 0].max()),
                                                   float(pts[:, 1].max()))))
                    k += n
                    continue
                if it.command in (5003, 5004):
                    shapes.append(FenceShape("circle", it.command == 5003,
                                             np.array([[gx[k], gy[k]]]), radius=it.param1))
                k += 1
        self.fence = shapes
        self._in_breach = False

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self._uncache()
        self.current = seq
        self.complete = False
        self._hold_until = None
        if self._on_current is not None:
            self._on_current(seq)
        return True

    # ------------------------------------------------------------------ modes
    def in_mission_mode(self) -> bool:
        return self.main == MAIN_AUTO and self.sub == SUB_MISSION

    def custom_mode(self) -> int:
        return custom_mode(self.main, self.sub if self.main == MAIN_AUTO else 0)

    def mission_state(self) -> int:
        if not self.items:
            return MS_NO_MISSION
        if self.complete:
            return MS_COMPLETE
        if not self.started:
            return MS_NOT_STARTED
        return MS_ACTIVE if self.in_mission_mode() else MS_PAUSED

    def mission_mode_flag(self) -> int:
        active = self.main == MAIN_AUTO and self.sub in (SUB_MISSION, SUB_TAKEOFF, SUB_LAND)
        return 1 if active else 2

    def landed_state(self) -> int:
        if self.st.on_ground:
            return LANDED_ON_GROUND
        if self.main == MAIN_AUTO and self.sub == SUB_TAKEOFF:
            return LANDED_TAKEOFF
        if self.main == MAIN_AUTO and self.sub == SUB_LAND:
            return LANDED_LANDING
        return LANDED_IN_AIR

    def set_mode(self, main: int, sub: int) -> bool:
        """DO_SET_MODE: only the AUTO modes (no RC in the SITL, as PX4 would deny)."""
        if main != MAIN_AUTO or sub not in (SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION,
                                            SUB_RTL, SUB_LAND):
            return False
        if sub == SUB_MISSION:
            if not self.items:
                return False
            if self.complete and self.st.on_ground:
                self.set_current(0)  # a finished mission restarts from the top on the ground
            self.main, self.sub = MAIN_AUTO, SUB_MISSION
            if self.armed:
                self.started = True
            return True
        if sub == SUB_TAKEOFF:
            return self.takeoff(math.nan)
        if sub in (SUB_LOITER, SUB_READY):
            self.hold_here()
        elif sub == SUB_RTL:
            self._rtl_phase = 0
        self.main, self.sub = MAIN_AUTO, sub
        return True

    def hold_here(self) -> None:
        st = self.st
        self.hold_sp = Setpoint("hold" if not st.on_ground else "idle", st.x, st.y, st.alt,
                                self.speed)
        self.main, self.sub = MAIN_AUTO, SUB_LOITER

    def hold_at(self, x: float, y: float, alt: float) -> None:
        self.hold_sp = Setpoint("goto", x, y, alt, self.speed)
        self.main, self.sub = MAIN_AUTO, SUB_LOITER

    def arm(self, arm: bool, force: bool = False) -> bool:
        if arm:
            self.armed = True
            self._landed_at = None
            if self.in_mission_mode() and self.items:
                self.started = True
            return True
        if not self.st.on_ground and not force:
            return False
        self.armed = False
        return True

    def takeoff(self, alt: float) -> bool:
        if not self.armed:
            return False
        self._takeoff_alt = alt if math.isfinite(alt) and alt > 0 else self.takeoff_alt_default
        self.main, self.sub = MAIN_AUTO, SUB_TAKEOFF
        return True

    def _text(self, text: str, severity: int = 4) -> None:
        if self._on_text is not None:
            self._on_text(text, severity)

    # ------------------------------------------------------------------ stepping
    def step(self, t: float, dt: float,
             on_sub: Callable[[float], bool] | None = None) -> None:
        """Advance one physics step; `on_sub(t)` after every sub-step (for sensing; True if
        it reported a cell). With `pause_on_event` (lockstep) the vehicle stops where it
        reported and keeps the rest of the step as credit for the next one, so that it is
        exactly at the centre while time is held and loses no time overall."""
        if not self.armed:
            self.st.vx = self.st.vy = self.st.vz = 0.0
            self.carry = 0.0
            return
        t -= self.carry
        dt += self.carry
        self.carry = 0.0
        remaining = dt
        for _ in range(64):  # bounded: each pass consumes time or completes an item
            sp = self._setpoint(t + dt - remaining)
            if sp is None:
                break
            used, reached = self.model.advance(self.st, sp, remaining)
            remaining -= used
            now = t + dt - remaining
            fired = on_sub(now) if on_sub is not None else False
            if reached and sp.final:
                before = (self.current, self.main, self.sub, self.complete, self._hold_until)
                self._reached(now)
                after = (self.current, self.main, self.sub, self.complete, self._hold_until)
                if used <= 1e-12 and before == after:
                    break
            elif used <= 1e-12 and not reached:
                break
            if remaining <= 1e-9:
                break
            if fired and self.pause_on_event:
                self.carry = remaining
                break
        self._check_landed(t + dt)
        self._fence_tick += 1
        if self.fence and self._fence_tick % 5 == 0:
            self._check_fence()

    def _setpoint(self, now: float) -> Setpoint | None:
        st = self.st
        if self.main == MAIN_AUTO and self.sub == SUB_TAKEOFF:
            return Setpoint("takeoff", st.x, st.y, getattr(self, "_takeoff_alt",
                                                           self.takeoff_alt_default), self.speed)
        if self.main == MAIN_AUTO and self.sub == SUB_LAND:
            if st.on_ground:
                return None
            return Setpoint("land", st.x, st.y, 0.0, self.speed)
        if self.main == MAIN_AUTO and self.sub == SUB_RTL:
            return self._rtl_setpoint()
        if self.in_mission_mode() and self.started:
            return self._mission_setpoint(now)
        if st.on_ground:
            return None
        return self.hold_sp or Setpoint("hold", st.x, st.y, st.alt, self.speed)

    def _rtl_setpoint(self) -> Setpoint | None:
        st = self.st
        if st.on_ground:
            return None
        hx, hy = self.home
        if math.hypot(hx - st.x, hy - st.y) > self._near() and self._rtl_phase == 0:
            return Setpoint("goto", hx, hy, max(st.alt, 1.0), self.speed, final=False)
        self._rtl_phase = 1
        return Setpoint("land", hx, hy, 0.0, self.speed)

    def _mission_setpoint(self, now: float) -> Setpoint | None:
        st = self.st
        if self.complete or not self.items:
            return None if st.on_ground else Setpoint("hold", st.x, st.y, st.alt, self.speed)
        if self._hold_until is not None:
            if now < self._hold_until - 1e-9:
                n = self.items[self.current]
                return Setpoint("hold", n.x, n.y, n.alt, self.speed)
            self._hold_until = None
            self._advance(now)
            return self._mission_setpoint(now)
        n = self.items[self.current]
        it = n.item
        cmd = it.command
        if cmd == 22:  # NAV_TAKEOFF: climb where we are
            return Setpoint("takeoff", st.x, st.y, n.alt if n.alt > 0
                            else self.takeoff_alt_default, self.speed)
        if cmd == 16 and self._wp_key == (self.current, self.speed):
            return self._wp_sp  # the common case, built once per waypoint
        if cmd == 16 or cmd == 17 or cmd == 19:
            nxt = self.items[self.current + 1] if self.current + 1 < len(self.items) else None
            passing = (cmd == 16 and it.param1 <= 0 and it.autocontinue == 1 and nxt is not None
                       and nxt.has_pos)
            if cmd == 17 and self._at(n):
                return Setpoint("hold", n.x, n.y, n.alt, self.speed, loiter_radius=it.param3)
            sp = Setpoint("goto", n.x, n.y, n.alt, self.speed,
                          accept_radius=it.param2 if cmd == 16 else 0.0, pass_through=passing)
            if cmd == 16:
                self._wp_key, self._wp_sp = (self.current, self.speed), sp
            return sp
        if cmd == 21:  # NAV_LAND at its position (or here without one)
            x, y = (n.x, n.y) if n.has_pos and (it.x or it.y) else (st.x, st.y)
            if math.hypot(x - st.x, y - st.y) > self._near() and not st.on_ground:
                return Setpoint("goto", x, y, st.alt, self.speed, final=False)
            return Setpoint("land", x, y, 0.0, self.speed)
        if cmd == 20:  # NAV_RETURN_TO_LAUNCH inside the mission
            return self._rtl_setpoint()
        # non-navigation items complete at once
        self._do_command(it)
        self._reached(now)
        return self._mission_setpoint(now) if not self.complete else None

    def _near(self) -> float:
        """Distance at which an approach leg hands over to landing / loitering: twice the
        model's acceptance radius (a plane circles at its turn radius), at least 1 m."""
        return max(2.0 * self.model.accept_radius(_GOTO), 1.0)

    def _at(self, n: NavItem) -> bool:
        st = self.st
        return math.hypot(n.x - st.x, n.y - st.y) <= self._near() + 1e-6

    def _do_command(self, it: MissionItem) -> None:
        if it.command == 178 and int(it.param1) in (0, 1):
            if it.param2 == -2:
                self.speed = self.cruise
            elif it.param2 > 0:
                self.speed = float(it.param2)

    def _reached(self, now: float) -> None:
        if self.main == MAIN_AUTO and self.sub == SUB_TAKEOFF:
            self.hold_here()
            return
        if self.main == MAIN_AUTO and self.sub in (SUB_LAND, SUB_RTL):
            return  # landing ends through _check_landed
        if not (self.in_mission_mode() and self.started) or self.complete or not self.items:
            return
        n = self.items[self.current]
        if n.item.command == 17:
            return  # NAV_LOITER_UNLIM never completes (PX4)
        if n.item.command in (16, 19) and n.item.param1 > 0 and self._hold_until is None:
            self._hold_until = now + float(n.item.param1)
            return
        self._advance(now)

    def _advance(self, now: float) -> None:
        n = self.items[self.current]
        self._uncache()
        self._rtl_phase = 0
        if self.current == self.last_waypoint_seq:
            self.goal_reached = True
        if self._on_reached is not None:
            self._on_reached(self.current, now)
        if n.item.autocontinue == 0 and self.current + 1 < len(self.items):
            self.current += 1
            if self._on_current is not None:
                self._on_current(self.current)
            self.hold_here()  # wait for the operator (PX4 pauses the mission)
            self.main, self.sub = MAIN_AUTO, SUB_LOITER
            return
        if self.current + 1 >= len(self.items):
            self.complete = True
            self.goal_reached = self.goal_reached or self.last_waypoint_seq < 0
            return
        self.current += 1
        if self._on_current is not None:
            self._on_current(self.current)

    def _check_landed(self, now: float) -> None:
        st = self.st
        if not st.on_ground:
            self._landed_at = None
            return
        landing = self.main == MAIN_AUTO and self.sub in (SUB_LAND, SUB_RTL)
        if self._landed_at is None and (landing or self.complete):
            self._landed_at = now
        if (self._landed_at is not None and self.disarm_after_land_s >= 0
                and now - self._landed_at >= self.disarm_after_land_s):
            self.armed = False
            self._landed_at = None
            self._text("Disarmed by auto disarm on land", 6)

    def _check_fence(self) -> None:
        st = self.st
        if st.on_ground or self.fence_action == "none":
            return
        breach = False
        incl = [s for s in self.fence if s.inclusion]
        for s in self.fence:
            if not s.inclusion and s.contains(st.x, st.y):
                breach = True
                break
        if not breach and incl and not any(s.contains(st.x, st.y) for s in incl):
            breach = True
        if breach and not self._in_breach:
            self.breaches += 1
            self._text("Geofence violated", 2)
            if self.fence_action == "hold":
                self.hold_here()
            elif self.fence_action == "rtl":
                self.set_mode(MAIN_AUTO, SUB_RTL)
            elif self.fence_action == "land":
                self.set_mode(MAIN_AUTO, SUB_LAND)
        self._in_breach = breach
