"""Table 2 metrics from what was flown (docs/model.md#metrics), for flights made elsewhere.

The in-process simulation keeps its own books; a mission flown over MAVLink (the SITL and
the replan daemon) is evaluated here from each UAV's visits (the cell centres it reached,
when, and what it sensed there), replaying the same order of events: instants in time
order, one instant in increasing UAV id, and at each visit first the entry (its prior
danger) and then the sensing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from mission_planner.habitat import Belief, truth_danger
from mission_planner.scenario import Cell, Grid, Scenario
from mission_planner.simulate import SAME_INSTANT_S, UavResult, flight_result, step_length

ObservedCell = tuple[Cell, bool]


@dataclass(frozen=True)
class Visit:
    time_s: float
    cell: Cell
    sensed: tuple[ObservedCell, ...] = ()


@dataclass
class Flight:
    """One UAV's flight: visits[0] is the start cell at t = 0 (take-off sensing)."""

    uav_id: int
    visits: list[Visit] = field(default_factory=list)
    lost: bool = False
    replans: int = 0


@dataclass(frozen=True)
class Heard:
    """Another UAV's report that reached a UAV over a limited link (a `[comms]` table)."""

    time_s: float     # when it arrived
    sent_s: float     # when its sender sensed it
    sender: int       # the sender's UAV id
    sensed: tuple[ObservedCell, ...] = ()


def block_centre(cells: Sequence[Cell], grid: Grid) -> Cell | None:
    """The centre of a 3 x 3 sensing block, also when the grid border clipped it."""
    if not cells:
        return None
    xs = sorted({c[0] for c in cells})
    ys = sorted({c[1] for c in cells})

    def mid(vals: list[int], n: int) -> int | None:
        if len(vals) == 3:
            return vals[1]
        if len(vals) == 2:
            return vals[0] if vals[0] == 0 else vals[1] if vals[1] == n - 1 else None
        if len(vals) == 1 and n == 1:
            return vals[0]
        return None

    x, y = mid(xs, grid.nx), mid(ys, grid.ny)
    return None if x is None or y is None else (x, y)


def model_times(scenario: Scenario, flight: Flight) -> list[float]:
    """Visit times as docs/model.md#timing fixes them (constant speed, centre to centre),
    with the simulation's own float arithmetic, so that equal instants compare equal."""
    speed = scenario.uav(flight.uav_id).speed_mps
    cell_m = scenario.grid.cell_size_m
    times: list[float] = []
    now = 0.0
    prev: Cell | None = None
    for v in flight.visits:
        if prev is not None:
            now = now + step_length(prev, v.cell) * cell_m / speed
        times.append(now)
        prev = v.cell
    return times


def _own_priors(scenario: Scenario, flight: Flight, times: list[float],
                heard: Sequence[Heard], tolerance_s: float) -> float:
    """A UAV's prior danger sum from its own belief: its own sensing and what it heard.

    At an instant a UAV enters its cell before the reports due then arrive, except those
    sent at that very instant, without delay, by a UAV of lower id (the simulation
    handles one instant's arrivals in increasing UAV id)."""
    belief = Belief.from_scenario(scenario)
    pending = sorted(heard, key=lambda h: (h.time_s, h.sent_s, h.sender))
    total = 0.0
    for k, v in enumerate(flight.visits):
        t = times[k]
        keep: list[Heard] = []
        for h in pending:
            same = abs(h.time_s - t) <= tolerance_s
            if h.time_s < t - tolerance_s or (same and h.time_s - h.sent_s <= tolerance_s
                                               and h.sender < flight.uav_id):
                belief.observe(h.sensed)
            else:
                keep.append(h)
        pending = keep
        if k > 0:
            total += float(belief.danger()[v.cell[1], v.cell[0]])
        belief.observe(v.sensed)
    return total


def evaluate(scenario: Scenario, flights: Sequence[Flight],
             use_model_times: bool = False,
             heard: Mapping[int, Sequence[Heard]] | None = None,
             heard_tolerance_s: float = SAME_INSTANT_S) -> list[UavResult]:
    """Per-UAV metrics, exactly as the in-process simulation computes them.

    With `use_model_times` the visit times are recomputed from the path (the `ideal`
    flight model in lockstep flies at docs/model.md#timing; its clock agrees to about a
    millisecond, which is not enough to order simultaneous events). With `heard` (UAV id
    -> the reports it received over a limited link) each UAV's prior danger comes from
    its own belief, as with a `[comms]` table; arrival times within `heard_tolerance_s`
    of a visit count as that instant."""
    belief = Belief.from_scenario(scenario)
    events: list[tuple[float, int, int, Visit]] = []
    for f in flights:
        times = model_times(scenario, f) if use_model_times else [v.time_s for v in f.visits]
        for k, v in enumerate(f.visits):
            events.append((times[k], f.uav_id, k, v))
    events.sort(key=lambda e: (e[0], e[1], e[2]))
    # group events into instants as the simulation does (SAME_INSTANT_S), then order each
    # instant by UAV id
    grouped: list[tuple[float, int, int, Visit]] = []
    start = 0
    while start < len(events):
        t0 = events[start][0]
        end = start
        while end < len(events) and events[end][0] - t0 <= SAME_INSTANT_S:
            end += 1
        grouped += sorted(((t0, uid, k, v) for _, uid, k, v in events[start:end]),
                          key=lambda e: (e[1], e[2]))
        start = end
    events = grouped
    prior: dict[int, float] = {f.uav_id: 0.0 for f in flights}
    for _, uid, k, v in events:
        if k > 0:
            prior[uid] += belief.danger_at(v.cell)  # the map entry, to the bit
        belief.observe(v.sensed)
    final = belief.danger()
    p_truth = truth_danger(scenario)
    out = []
    for f in sorted(flights, key=lambda f: f.uav_id):
        if heard is not None:
            times = model_times(scenario, f) if use_model_times else [v.time_s
                                                                       for v in f.visits]
            prior[f.uav_id] = _own_priors(scenario, f, times, heard.get(f.uav_id, ()),
                                          heard_tolerance_s)
        cells = [v.cell for v in f.visits]
        arrived = bool(cells) and cells[-1] == scenario.uav(f.uav_id).goal and not f.lost
        out.append(flight_result(scenario, f.uav_id, cells, prior[f.uav_id], final, p_truth,
                                 arrived=arrived, lost=f.lost, replans=f.replans))
    return out
