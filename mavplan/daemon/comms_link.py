"""The scenario's `[comms]` link between the agents of a lockstep run, on simulated time.

In lockstep (docs/loop.md) the SITL holds simulated time at every event. This is the fake
swarm link of a scenario with a `[comms]` table (docs/scenario.md): range, relay, latency,
loss and recovery apply to the agents' observation messages exactly as the in-process
simulation applies them (mission_planner/comms.py): each report is decided per receiver
from where every UAV is at the report's simulated time, with the same keyed loss draws, and
its UDP datagram goes out once the receiver's simulated clock (its latest STEP) reaches
the arrival time. Decisions wait until every flying UAV's agent has seen the STEP of that
instant, so they do not depend on thread timing. The link model needs everyone's position,
so every agent of such a run lives in one process (`mavplan replan` without `--uav`).

An agent acknowledges a STEP once `step_ready` holds: every report the fleet issued so far
was decided, and it holds every report due to it by the STEP's time. Its ACK names the
next arrival (`next_instant`), and the SITL holds time there as well, so a report is acted
on when it arrives (to the SITL's 20 ms physics step), not at the next cell centre.
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
from dataclasses import dataclass, field

from mavlink_bridge import lockstep as ls
from mavlink_bridge.observations import Observation
from mavplan.daemon.store import ObservationStore
from mission_planner.comms import CommsLink, Position
from mission_planner.scenario import Cell, Scenario
from mission_planner.simulate import step_length

__all__ = ["CLOCK_TOLERANCE_S", "Delivery", "LockstepComms"]

CLOCK_TOLERANCE_S = 0.005
"""Times this close are one instant: the SITL's report times agree with the model's
centre-to-centre times to about a millisecond (docs/loop.md, lockstep)."""


@dataclass(frozen=True)
class Delivery:
    """One report that reached one agent: when it was sent and when it arrived."""

    receiver: int          # agent id
    sender: int            # agent id (the observer)
    seq: int
    sent_s: float
    arrival_s: float
    cells: tuple[tuple[Cell, bool], ...]


@dataclass
class _Track:
    """Where one UAV has been: every centre reached (time, cell), and its latest STEP."""

    centres: list[tuple[float, Cell]]
    step: ls.Step | None = None
    finished_s: float = math.inf   # when its vehicle was done
    lost_s: float = math.inf       # when it was shot down


@dataclass(order=True)
class _Send:
    """An attempt not decided yet (a new report, or a retry to one receiver)."""

    time_s: float
    order: int
    sender: int = field(compare=False)
    obs: Observation = field(compare=False)
    attempt: int = field(compare=False, default=0)
    receiver: int | None = field(compare=False, default=None)   # None: every other agent


class LockstepComms:
    """The link model shared by the agents of one process (all of the fleet's)."""

    def __init__(self, scenario: Scenario, seed: int) -> None:
        if scenario.comms is None:
            raise ValueError("LockstepComms needs a scenario with a [comms] table")
        self.scenario = scenario
        self.link = CommsLink(scenario.comms, seed)
        self.cell_m = scenario.grid.cell_size_m
        self._uav_of = {i + 1: u.id for i, u in enumerate(scenario.fleet.uavs)}
        self._speed = {i + 1: u.speed_mps for i, u in enumerate(scenario.fleet.uavs)}
        self._tracks = {i + 1: _Track([(0.0, u.start)])
                        for i, u in enumerate(scenario.fleet.uavs)}
        self._lock = threading.Lock()
        self._order = itertools.count()
        self._undecided: list[_Send] = []
        self._shared: set[tuple[int, int]] = set()
        # per sender: decided deliveries not sent yet, (arrival, order, delivery, obs)
        self._outgoing: dict[int, list[tuple[float, int, Delivery, Observation]]] = {
            a: [] for a in self._tracks}
        self._due: dict[int, list[Delivery]] = {a: [] for a in self._tracks}  # per receiver
        self.deliveries: list[Delivery] = []

    # ------------------------------------------------------------------ inputs

    def post_step(self, agent: int, step: ls.Step) -> None:
        """An agent's vehicle reported a STEP: where it is at simulated time step.time_s."""
        with self._lock:
            tr = self._tracks[agent]
            if tr.step is not None and step.step <= tr.step.step:
                return
            tr.step = step
            if step.state in (ls.STATE_AT_CENTRE, ls.STATE_DONE):
                t_last, c_last = tr.centres[-1]
                if step.cell != c_last and step.time_s > t_last:
                    tr.centres.append((step.time_s, step.cell))
            if step.state == ls.STATE_DONE:
                tr.finished_s = min(tr.finished_s, step.time_s)
            elif step.state == ls.STATE_LOST:
                tr.lost_s = min(tr.lost_s, step.time_s)
            self._decide()

    def share(self, agent: int, obs: Observation) -> None:
        """An agent's own report, to be sent to the others over the link model."""
        with self._lock:
            key = (obs.observer, obs.seq)
            if key in self._shared:
                return
            self._shared.add(key)
            heapq.heappush(self._undecided,
                           _Send(obs.time_ms / 1000.0, next(self._order), agent, obs))
            self._decide()

    # ------------------------------------------------------------------ outputs

    def release(self, sender: int) -> list[tuple[int, Observation]]:
        """(receiver agent, observation) pairs whose arrival time the receiver's clock has
        reached: the sender's transport sends them now."""
        out: list[tuple[int, Observation]] = []
        with self._lock:
            heap = self._outgoing[sender]
            if not heap:
                return out
            latest = max(self._clock(a) for a in self._tracks) + CLOCK_TOLERANCE_S
            keep: list[tuple[float, int, Delivery, Observation]] = []
            while heap and heap[0][0] <= latest:   # later ones: no receiver is there yet
                item = heapq.heappop(heap)
                d = item[2]
                clock = self._clock(d.receiver)
                if d.arrival_s <= clock + CLOCK_TOLERANCE_S:
                    out.append((d.receiver, item[3]))
                elif not self._done(d.receiver):   # a finished receiver's clock stays
                    keep.append(item)
            for item in keep:
                heapq.heappush(heap, item)
        return out

    def step_ready(self, agent: int, step: ls.Step, store: ObservationStore) -> bool:
        """Every report of the fleet so far is decided, none is still to be decided for
        this instant, and `store` holds every one due to `agent` by step.time_s."""
        with self._lock:
            self._decide()
            if len(self._shared) < step.total_reports:
                return False
            horizon = step.time_s + CLOCK_TOLERANCE_S
            # an attempt of this instant still open because a flying UAV's agent has not
            # seen this STEP yet: wait for it. One open because a UAV left a centre in
            # this physics step (where it flies next is known only at the next STEP) is
            # decided then: that receiver is between centres, so acting on the report at
            # the next STEP gives the same flight.
            if (self._undecided and self._undecided[0].time_s <= horizon
                    and self._lagging()):
                return False
            return all(store.has(d.sender, d.seq) for d in self._due[agent]
                       if d.arrival_s <= horizon)

    def next_instant(self, after: float) -> float:
        """The first simulated time after `after` at which a report arrives or is tried
        again (inf: none known): the SITL stops time there too, so that a receiver acts
        on a report when it arrives, as in the simulation."""
        with self._lock:
            times = [item[0] for heap in self._outgoing.values() for item in heap
                     if not self._done(item[2].receiver)]
            times += [s.time_s for s in self._undecided]
            later = [t for t in times if t > after + CLOCK_TOLERANCE_S]
            return min(later, default=math.inf)

    def heard(self, agent: int) -> list[Delivery]:
        """Every report delivered to `agent`, in arrival order."""
        with self._lock:
            return sorted(self._due[agent], key=lambda d: (d.arrival_s, d.sent_s, d.sender))

    # ------------------------------------------------------------------ the model

    def _clock(self, agent: int) -> float:
        st = self._tracks[agent].step
        return -math.inf if st is None else st.time_s

    def _done(self, agent: int) -> bool:
        tr = self._tracks[agent]
        return min(tr.finished_s, tr.lost_s) < math.inf

    def _lagging(self) -> bool:
        """A flying UAV's agent has not posted the latest STEP yet."""
        latest = max((tr.step.step for tr in self._tracks.values() if tr.step is not None),
                     default=-1)
        return any(tr.step is None or tr.step.step < latest for tr in self._tracks.values()
                   if min(tr.finished_s, tr.lost_s) == math.inf)

    def _known_until(self, t: float) -> bool:
        """Every UAV still flying at t has reported a STEP at or after t."""
        for tr in self._tracks.values():
            if min(tr.finished_s, tr.lost_s) <= t + CLOCK_TOLERANCE_S:
                continue
            if tr.step is None or tr.step.time_s < t - CLOCK_TOLERANCE_S:
                return False
        return True

    def _position(self, agent: int, t: float) -> Position | None:
        """Metres in the grid frame at t (None: shot down by then)."""
        tr = self._tracks[agent]
        if tr.lost_s <= t + CLOCK_TOLERANCE_S:
            return None
        k = max(i for i, (tc, _) in enumerate(tr.centres) if tc <= t + CLOCK_TOLERANCE_S
                or i == 0)
        t0, (x0, y0) = tr.centres[k]
        nxt: Cell | None = None
        t1 = math.inf
        if k + 1 < len(tr.centres):
            t1, nxt = tr.centres[k + 1]
        elif (tr.step is not None and tr.step.state == ls.STATE_FLYING
              and tr.step.next_cell[0] >= 0 and tr.finished_s == math.inf):
            nxt = tr.step.next_cell
            t1 = t0 + step_length(tr.centres[k][1], nxt) * self.cell_m / self._speed[agent]
        x, y = float(x0), float(y0)
        if nxt is not None and t1 > t0 and t > t0:
            f = min((t - t0) / (t1 - t0), 1.0)
            x, y = x0 + f * (nxt[0] - x0), y0 + f * (nxt[1] - y0)
        return ((x + 0.5) * self.cell_m, (y + 0.5) * self.cell_m)

    def _flying(self, agent: int, t: float) -> bool:
        tr = self._tracks[agent]
        return min(tr.finished_s, tr.lost_s) > t - CLOCK_TOLERANCE_S

    def _decide(self) -> None:
        """Decide, in time order, every attempt whose instant all agents have reached."""
        while self._undecided and self._known_until(self._undecided[0].time_s):
            s = heapq.heappop(self._undecided)
            t = s.time_s
            if s.receiver is None:
                receivers = [a for a in self._tracks if a != s.sender and self._flying(a, t)]
            else:
                receivers = [s.receiver] if self._flying(s.receiver, t) else []
            if not receivers:
                continue
            positions: dict[int, Position] = {}
            for a in self._tracks:
                p = self._position(a, t)
                if p is not None:
                    positions[self._uav_of[a]] = p
            by_uav = {self._uav_of[a]: a for a in receivers}
            for att in self.link.send(t, self._uav_of[s.sender], list(by_uav), positions,
                                      s.obs.seq, s.attempt):
                r = by_uav[att.receiver]
                if att.delivered:
                    d = Delivery(r, s.sender, s.obs.seq, t, att.arrival_s, s.obs.cells)
                    self._due[r].append(d)
                    self.deliveries.append(d)
                    heapq.heappush(self._outgoing[s.sender],
                                   (att.arrival_s, next(self._order), d, s.obs))
                else:
                    again = self.link.retry_at(t)
                    if again is not None:
                        heapq.heappush(self._undecided, _Send(again, next(self._order),
                                                              s.sender, s.obs, s.attempt + 1,
                                                              r))
