"""Flight models: how a vehicle moves toward its navigator's setpoint in one physics step.

All models work in the grid frame in metres (x along grid +x, y along grid +y;
docs/model.md#habitat), altitude in metres above home. A model only moves the vehicle; the navigator
(sitl/navigator.py) decides what to fly. `advance(state, setpoint, dt)` returns how much of
`dt` it used and whether the setpoint was reached, so that the navigator can start the
next item within the same step (exact timing for `ideal`).

- `ideal`: straight legs at constant speed, instant turns, climbs, take-off and landing,
  every waypoint reached exactly at its position. A UAV therefore reaches the next cell
  centre d * cell_size / v seconds after the previous one (docs/model.md#timing), and a run
  compares cell for cell with the in-process simulation.
- `quad`: multicopter with a speed limit, horizontal acceleration limit, climb and descent
  rates; it brakes for the last waypoint and turns through intermediate ones.
- `plane`: fixed wing at constant cruise speed with a minimum turn radius; it passes
  waypoints (acceptance radius at least the turn radius), loiters on a circle, and lands by
  descending at its sink rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

MODELS = ("ideal", "quad", "plane")


@dataclass
class KinState:
    """Kinematic state in the grid frame (metres, m/s); yaw clockwise from grid +y."""

    x: float
    y: float
    alt: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    yaw: float = 0.0
    yaw_rate: float = 0.0
    roll: float = 0.0
    on_ground: bool = True


class Setpoint(NamedTuple):
    """What the navigator wants now. kind: goto | takeoff | land | hold | idle.

    A NamedTuple, not a dataclass: one is built per vehicle per physics step."""

    kind: str
    x: float = 0.0
    y: float = 0.0
    alt: float = 0.0
    speed: float = 10.0
    accept_radius: float = 0.0  # 0 = the model's default (PX4 NAV_ACC_RAD)
    pass_through: bool = False  # another waypoint follows: do not stop here
    loiter_radius: float = 0.0
    final: bool = True  # reaching it completes the navigator's item (False: approach leg)


@dataclass(frozen=True)
class ModelParams:
    max_speed: float = 20.0
    accel: float = 3.0          # m/s^2, horizontal (quad)
    climb_rate: float = 3.0     # m/s (PX4 MPC_Z_VEL_MAX_UP)
    descent_rate: float = 1.5   # m/s
    land_speed: float = 1.0     # m/s (PX4 MPC_LAND_SPEED ~0.7)
    acc_radius: float = 2.0     # m (PX4 NAV_ACC_RAD SITL default)
    alt_radius: float = 0.8     # m (PX4 NAV_MC_ALT_RAD)
    turn_radius: float = 60.0   # m (plane)
    min_speed: float = 10.0     # m/s (plane stall margin)
    sink_rate: float = 2.0      # m/s (plane landing)


def _heading(dx: float, dy: float) -> float:
    return math.atan2(dx, dy)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class FlightModel:
    """Base class: subclasses implement `advance`."""

    name = "base"

    def __init__(self, params: ModelParams | None = None) -> None:
        self.p = params or ModelParams()

    def default_accept_radius(self) -> float:
        return self.p.acc_radius

    def accept_radius(self, sp: Setpoint) -> float:
        return sp.accept_radius if sp.accept_radius > 1e-6 else self.default_accept_radius()

    def advance(self, st: KinState, sp: Setpoint, dt: float) -> tuple[float, bool]:
        raise NotImplementedError


class IdealModel(FlightModel):
    """Constant speed, instant everything else (docs/model.md#timing timing)."""

    name = "ideal"
    lattice_m: float | None = None  # cell size: stop on every cell centre a leg crosses

    def default_accept_radius(self) -> float:
        return 0.0

    _cache: tuple[float, float, float, float] | None = None  # target x, y -> stop x, y
    _cache_none: tuple[float, float] | None = None  # target whose leg crosses no centres

    def _stop_ahead(self, x: float, y: float, tx: float, ty: float, dx: float, dy: float,
                    d: float) -> tuple[float, float, float] | None:
        """_next_centre, cached per leg: recomputed only once the cached stop is behind."""
        c = self._cache
        if c is not None and c[0] == tx and c[1] == ty:
            sx, sy = c[2], c[3]
            if (sx - x) * dx + (sy - y) * dy > 1e-9 * d:
                return math.hypot(sx - x, sy - y), sx, sy
        elif self._cache_none == (tx, ty):
            return None
        stop = self._next_centre(x, y, dx / d, dy / d)
        if stop is None:
            self._cache_none = (tx, ty)
            return None
        self._cache = (tx, ty, stop[1], stop[2])
        return stop

    def _next_centre(self, x: float, y: float, ux: float,
                     uy: float) -> tuple[float, float, float] | None:
        """(distance, x, y) of the next cell centre ahead on a line through cell centres
        in one of the 8 grid directions, or None when the motion is not on such a line."""
        s = self.lattice_m
        assert s is not None
        ang = math.atan2(uy, ux)
        k = round(ang / (math.pi / 4))
        if abs(ang - k * math.pi / 4) > 1e-4:
            return None
        ddx, ddy = round(math.cos(k * math.pi / 4)), round(math.sin(k * math.pi / 4))
        px, py = x / s - 0.5, y / s - 0.5  # centre-lattice coordinates
        tol = 1e-3
        if ddy == 0 and abs(py - round(py)) > tol:
            return None
        if ddx == 0 and abs(px - round(px)) > tol:
            return None
        if ddx and ddy and abs((px - ddx * ddy * py) - round(px - ddx * ddy * py)) > tol:
            return None
        if ddx:
            nxt = math.floor(px + tol) + 1 if ddx > 0 else math.ceil(px - tol) - 1
            t = (nxt - px) / ddx
        else:
            nxt = math.floor(py + tol) + 1 if ddy > 0 else math.ceil(py - tol) - 1
            t = (nxt - py) / ddy
        cx, cy = round(px + t * ddx), round(py + t * ddy)
        dist = math.hypot(cx - px, cy - py) * s
        return dist, (cx + 0.5) * s, (cy + 0.5) * s

    def advance(self, st: KinState, sp: Setpoint, dt: float) -> tuple[float, bool]:
        if sp.kind == "takeoff":
            st.alt, st.on_ground = sp.alt, False
            st.vx = st.vy = st.vz = 0.0
            return 0.0, True
        if sp.kind == "land":
            st.x, st.y, st.alt, st.on_ground = sp.x, sp.y, 0.0, True
            st.vx = st.vy = st.vz = 0.0
            return 0.0, True
        if sp.kind != "goto":
            st.vx = st.vy = st.vz = 0.0
            return dt, False
        st.alt, st.on_ground = sp.alt, False
        dx, dy = sp.x - st.x, sp.y - st.y
        d = math.hypot(dx, dy)
        v = max(sp.speed, 1e-3)
        if self.lattice_m and d > 1e-9:
            stop = self._stop_ahead(st.x, st.y, sp.x, sp.y, dx, dy, d)
            if stop is not None and stop[0] < d - 0.05 and stop[0] <= v * dt:  # not the target
                # a cell centre on the way (legs of merged collinear cells): stop on it,
                # so that it is sensed exactly there, then go on within the same step
                st.yaw = _heading(dx, dy)
                st.vx, st.vy = v * dx / d, v * dy / d
                st.x, st.y = stop[1], stop[2]
                return stop[0] / v, False
        if d <= v * dt:
            if d > 0.0:
                st.yaw = _heading(dx, dy)
                st.vx, st.vy = v * dx / d, v * dy / d
            st.x, st.y = sp.x, sp.y
            return d / v, True
        ux, uy = dx / d, dy / d
        st.x += ux * v * dt
        st.y += uy * v * dt
        st.vx, st.vy, st.vz = ux * v, uy * v, 0.0
        st.yaw = _heading(dx, dy)
        return dt, False


class QuadModel(FlightModel):
    """Multicopter: speed, acceleration, climb and descent limits."""

    name = "quad"

    def _vertical(self, st: KinState, target: float, dt: float, down_rate: float) -> None:
        err = target - st.alt
        vz = max(-down_rate, min(self.p.climb_rate, err / dt if dt > 0 else 0.0))
        st.vz = vz
        st.alt = max(0.0, st.alt + vz * dt)

    def _horizontal(self, st: KinState, tx: float, ty: float, speed: float, brake: bool,
                    dt: float) -> float:
        dx, dy = tx - st.x, ty - st.y
        d = math.hypot(dx, dy)
        vmax = min(speed, self.p.max_speed)
        if brake:
            vmax = min(vmax, math.sqrt(2.0 * self.p.accel * d), d / dt if dt > 0 else vmax)
        if d > 1e-9:
            dvx, dvy = vmax * dx / d - st.vx, vmax * dy / d - st.vy
        else:
            dvx, dvy = -st.vx, -st.vy
        dv = math.hypot(dvx, dvy)
        lim = self.p.accel * dt
        if dv > lim:
            dvx, dvy = dvx * lim / dv, dvy * lim / dv
        ax, ay = dvx / dt if dt > 0 else 0.0, dvy / dt if dt > 0 else 0.0
        st.vx += dvx
        st.vy += dvy
        st.x += st.vx * dt
        st.y += st.vy * dt
        sp = math.hypot(st.vx, st.vy)
        if sp > 0.5:
            new_yaw = _heading(st.vx, st.vy)
            st.yaw_rate = _wrap(new_yaw - st.yaw) / dt if dt > 0 else 0.0
            st.yaw = new_yaw
        else:
            st.yaw_rate = 0.0
        # bank angle that produces the commanded lateral acceleration (for ATTITUDE)
        st.roll = math.atan2(ax * math.cos(st.yaw) - ay * math.sin(st.yaw), 9.81)
        return math.hypot(tx - st.x, ty - st.y)

    def advance(self, st: KinState, sp: Setpoint, dt: float) -> tuple[float, bool]:
        if sp.kind == "takeoff":
            st.on_ground = False
            self._horizontal(st, st.x, st.y, 0.0, True, dt)
            self._vertical(st, sp.alt, dt, self.p.descent_rate)
            return dt, st.alt >= sp.alt - self.p.alt_radius
        if sp.kind == "land":
            d = self._horizontal(st, sp.x, sp.y, sp.speed, True, dt)
            if d < max(self.accept_radius(sp), 1.0):
                self._vertical(st, 0.0, dt, self.p.land_speed)
            if st.alt <= 0.0:
                st.alt, st.vz, st.on_ground = 0.0, 0.0, True
                st.vx = st.vy = 0.0
                return dt, True
            return dt, False
        if sp.kind in ("hold", "idle"):
            if not st.on_ground:
                self._horizontal(st, sp.x, sp.y, sp.speed, True, dt)
                self._vertical(st, sp.alt, dt, self.p.descent_rate)
            return dt, False
        st.on_ground = False
        d = self._horizontal(st, sp.x, sp.y, sp.speed, not sp.pass_through, dt)
        self._vertical(st, sp.alt, dt, self.p.descent_rate)
        reached = d <= self.accept_radius(sp) and abs(st.alt - sp.alt) <= self.p.alt_radius
        return dt, reached


class PlaneModel(FlightModel):
    """Fixed wing: constant cruise speed, bounded turn rate v / R, passes waypoints."""

    name = "plane"

    def default_accept_radius(self) -> float:
        return self.p.turn_radius

    def accept_radius(self, sp: Setpoint) -> float:
        return max(super().accept_radius(sp), self.p.turn_radius)

    def _fly_heading(self, st: KinState, want: float, speed: float, dt: float) -> None:
        v = max(self.p.min_speed, min(speed, self.p.max_speed))
        max_rate = v / self.p.turn_radius
        err = _wrap(want - st.yaw)
        rate = max(-max_rate, min(max_rate, err / dt if dt > 0 else 0.0))
        st.yaw = _wrap(st.yaw + rate * dt)
        st.yaw_rate = rate
        st.roll = math.atan2(v * rate, 9.81)
        st.vx, st.vy = v * math.sin(st.yaw), v * math.cos(st.yaw)
        st.x += st.vx * dt
        st.y += st.vy * dt

    def _vertical(self, st: KinState, target: float, dt: float, down: float) -> None:
        err = target - st.alt
        vz = max(-down, min(self.p.climb_rate, err / dt if dt > 0 else 0.0))
        st.vz = vz
        st.alt = max(0.0, st.alt + vz * dt)

    def _orbit_heading(self, st: KinState, cx: float, cy: float, r: float) -> float:
        dx, dy = st.x - cx, st.y - cy
        d = math.hypot(dx, dy)
        radial = _heading(dx, dy)
        # tangent (clockwise), pulled in or out in proportion to the radius error
        corr = max(-1.0, min(1.0, (d - r) / r))
        return radial + math.pi / 2.0 + corr * math.pi / 2.0

    def advance(self, st: KinState, sp: Setpoint, dt: float) -> tuple[float, bool]:
        if sp.kind == "idle" and st.on_ground:
            st.vx = st.vy = st.vz = 0.0
            return dt, False
        if sp.kind == "takeoff":
            st.on_ground = False
            self._fly_heading(st, st.yaw, sp.speed, dt)
            self._vertical(st, sp.alt, dt, self.p.descent_rate)
            return dt, st.alt >= sp.alt - 1.0
        r = sp.loiter_radius if sp.loiter_radius > 1e-6 else self.p.turn_radius
        r = max(r, self.p.turn_radius)
        dist = math.hypot(sp.x - st.x, sp.y - st.y)
        if sp.kind == "land":
            want = (_heading(sp.x - st.x, sp.y - st.y) if dist > 2.0 * r
                    else self._orbit_heading(st, sp.x, sp.y, r))
            self._fly_heading(st, want, sp.speed, dt)
            self._vertical(st, 0.0, dt, self.p.sink_rate)
            if st.alt <= 0.0:
                st.alt, st.on_ground = 0.0, True
                st.vx = st.vy = st.vz = st.yaw_rate = st.roll = 0.0
                return dt, True
            return dt, False
        if sp.kind in ("hold", "idle"):
            self._fly_heading(st, self._orbit_heading(st, sp.x, sp.y, r), sp.speed, dt)
            self._vertical(st, sp.alt, dt, self.p.descent_rate)
            return dt, False
        self._fly_heading(st, _heading(sp.x - st.x, sp.y - st.y), sp.speed, dt)
        self._vertical(st, sp.alt, dt, self.p.descent_rate)
        dist = math.hypot(sp.x - st.x, sp.y - st.y)
        return dt, dist <= self.accept_radius(sp)


def make_model(name: str, params: ModelParams | None = None) -> FlightModel:
    if name == "ideal":
        return IdealModel(params)
    if name == "quad":
        return QuadModel(params)
    if name == "plane":
        return PlaneModel(params)
    raise ValueError(f"unknown flight model {name!r} (choose from {', '.join(MODELS)})")
