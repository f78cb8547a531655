"""Lockstep between the SITL fleet and the replan agents (docs/protocol.md, lockstep):
the fleet holds simulated time at each event until every agent has acknowledged the STEP
that tells it where its vehicle is.

`VehicleLockstep` is one vehicle's side: its state for a STEP, the STEP sent to its agent,
the agent's ACK. `FleetLockstep` is the fleet's: the current step, who still has to
acknowledge it, who is out of the loop (done or lost, once told), the re-sends.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from mavlink_bridge import lockstep as ls
from mavlink_bridge.dialect import mavlink

if TYPE_CHECKING:
    from sitl.vehicle import Vehicle

__all__ = ["FleetLockstep", "VehicleLockstep"]

M = mavlink
NO_CELL = (-1, -1)
STATUS_WALL_S = 0.5  # HEARTBEAT and status in wall time while time is held


class VehicleLockstep:
    """One vehicle's lockstep hooks; `on_ack(step)` is the fleet's."""

    def __init__(self, v: Vehicle) -> None:
        self.v = v
        self.on_ack: Callable[[int], None] | None = None
        self.wake_s = math.inf   # the last ACK's wake-up time (simulated seconds)

    def state(self, at_centre: bool) -> tuple[int, tuple[int, int], tuple[int, int]]:
        """(state, last cell centre reached, next centre) for a lockstep STEP."""
        v = self.v
        nav = v.nav
        last = v.sensing.sensor.last or v.uav.start
        if not v.alive:
            return ls.STATE_LOST, v.shot_at or last, NO_CELL
        if nav.goal_reached or (nav.complete and nav.items):
            return ls.STATE_DONE, last, NO_CELL
        if not (nav.armed and nav.started):
            return ls.STATE_GROUND, last, NO_CELL
        return (ls.STATE_AT_CENTRE if at_centre else ls.STATE_FLYING), last, self.next_centre(last)

    def next_centre(self, last: tuple[int, int]) -> tuple[int, int]:
        """The next cell centre on the way to the current mission item's position: one
        8-connected step from the last centre toward it (legs join cell centres)."""
        nav = self.v.nav
        if not nav.items or nav.current >= len(nav.items):
            return NO_CELL
        s = self.v.scenario.grid.cell_size_m
        for n in nav.items[nav.current:]:
            if not n.has_pos:
                continue
            tx, ty = math.floor(n.x / s), math.floor(n.y / s)
            if (tx, ty) == last:
                continue
            dx = (tx > last[0]) - (tx < last[0])
            dy = (ty > last[1]) - (ty < last[1])
            return (last[0] + dx, last[1] + dy)
        return NO_CELL

    def send_step(self, step: ls.Step) -> None:
        """A lockstep STEP to this vehicle's agent (sent even once shot down: it is the
        simulator telling the agent, not the vehicle talking)."""
        n, data = ls.tunnel_fields(ls.encode_step(step))
        self.v.out.force(self.v.enc.pack_msg(
            M.MAVLink_tunnel_message(0, 0, ls.PAYLOAD_TYPE_LOCKSTEP, n, data)))

    def handle(self, msg: Any) -> None:
        """A TUNNEL of the lockstep payload type from the agent (an ACK)."""
        v = self.v
        if msg.target_system not in (v.sysid, 0):
            v.stats.rx_not_for_us += 1
            return
        try:
            m = ls.decode(bytes(msg.payload)[:min(int(msg.payload_length), 128)])
        except ValueError:
            v.stats.tunnel_malformed += 1
            return
        if isinstance(m, ls.Ack) and self.on_ack is not None:
            self.wake_s = m.wake_s
            self.on_ack(m.step)


class FleetLockstep:
    """The fleet's side: steps issued, acks awaited (vehicles by 0-based index)."""

    def __init__(self, vehicles: Sequence[Vehicle], resend_s: float) -> None:
        self.vehicles = vehicles  # the fleet's own list: a reboot replaces an entry
        self.resend_s = resend_s
        self.step = -1
        self.waiting: set[int] = set()
        self.event = False  # something happened that the agents must be told of
        self._finished: set[int] = set()
        self._centre: set[int] = set()
        self._msgs: dict[int, ls.Step] = {}
        self._sent = 0.0
        self._status = 0.0
        self._t = 0.0              # the fleet's simulated time after the last tick
        self._wake = math.inf      # an agent asked for a step at this simulated time
        self._idle: tuple[float, float] | None = None  # (wall, sim) when all left the loop

    def attach(self, i: int, v: Vehicle) -> None:
        """Vehicle i (new, or rebooted) is in the loop and its acks come here."""
        v.lockstep.on_ack = self._ack_handler(i)
        self._finished.discard(i)

    @property
    def all_finished(self) -> bool:
        """Every vehicle is out of the loop (done or lost, and told)."""
        return len(self._finished) >= len(self.vehicles)

    def target(self, now: float, t: float) -> float:
        """How far simulated time may run now: held while an agent has a step to
        acknowledge; free up to the next event otherwise; in real time once every vehicle
        is out of the loop (nothing is waited for any more: running free would only burn
        a core until the agents and the SITL are stopped)."""
        if self.waiting:
            self._idle = None
            return t
        if not self.all_finished:
            self._idle = None
            return math.inf
        if self._idle is None:
            self._idle = (now, t)
        return self._idle[1] + (now - self._idle[0])

    def _ack_handler(self, i: int) -> Callable[[int], None]:
        def on_ack(step: int) -> None:
            if step == self.step and i in self.waiting:
                self.waiting.discard(i)
                v = self.vehicles[i]
                # a wake-up that this physics step has passed already (asked at a centre
                # reached within it): the next physics step is a step of its own
                if math.isfinite(v.lockstep.wake_s):
                    self._wake = min(self._wake, max(v.lockstep.wake_s, self._t))
                state = v.lockstep.state(False)[0]
                if state in (ls.STATE_DONE, ls.STATE_LOST):  # acknowledged: out of the loop
                    self._finished.add(i)
        return on_ack

    def tick_s(self, t: float, dt: float) -> float:
        """The length of the physics step from `t`: `dt`, or shorter so that it ends at
        the wake-up time an agent's ACK asked for, and that instant is a step of its own
        (two reports arriving within one 20 ms step are acted on apart, as in the
        simulation)."""
        if t + 1e-6 < self._wake < t + dt - 1e-9:
            return self._wake - t
        return dt

    def before_tick(self, alive: Sequence[Vehicle]) -> list[tuple[int, bool, bool]]:
        return [(v.sensing.obs_seq, v.nav.goal_reached, v.nav.complete) for v in alive]

    def after_tick(self, alive: Sequence[Vehicle], before: list[tuple[int, bool, bool]],
                   t: float) -> None:
        """Note who reported a cell, reached its goal, completed or was shot down, and
        whether simulated time `t` reached the wake-up time an agent's ACK asked for."""
        self._t = t
        if t >= self._wake - 1e-9:
            self.event = True   # an agent's message is due: a step of its own
        for k, v in enumerate(alive):
            now = (v.sensing.obs_seq, v.nav.goal_reached, v.nav.complete)
            if now[0] != before[k][0]:
                self._centre.add(v.sysid - 1)
            if now != before[k] or not v.alive:
                self.event = True

    def issue(self, now: float, t: float) -> None:
        """Freeze simulated time: tell every vehicle's agent where it is, wait for acks.

        A step is issued at t = 0 and after every physics step in which a vehicle reported
        a cell, reached its goal, completed its mission or was shot down, or that reached
        the wake-up time an agent's ACK asked for. Agents of vehicles that are done or
        lost (once told) are not waited for."""
        self.step += 1
        self.event = False
        self._wake = math.inf
        total = sum(v.sensing.obs_seq for v in self.vehicles)
        self.waiting = set()
        for i, v in enumerate(self.vehicles):
            if i in self._finished:
                continue
            centre = i in self._centre
            state, cell, nxt = v.lockstep.state(centre)
            when = v.sensing.last_report_time if centre else t
            step = ls.Step(self.step, when, state, cell, nxt, total, v.sysid)
            v.lockstep.send_step(step)
            self._msgs[i] = step
            if state == ls.STATE_LOST:
                self._finished.add(i)  # it cannot hear an ack any more
            else:
                self.waiting.add(i)
        self._centre = set()
        self._sent = now

    def keepalive(self, now: float) -> None:
        """While time is held: re-send the pending STEP (lost, or the agent not up yet),
        and send HEARTBEATs and the vehicle's status in wall time, so that no client
        declares a timeout and every agent knows the status of the held instant."""
        if now - self._sent >= self.resend_s:
            self._sent = now
            for i in self.waiting:
                self.vehicles[i].lockstep.send_step(self._msgs[i])
        if now - self._status >= STATUS_WALL_S:
            self._status = now
            for v in self.vehicles:
                v.streams.status_now()
