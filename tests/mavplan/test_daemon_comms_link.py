"""The [comms] link model between lockstep agents, on simulated time (no sockets)."""

from __future__ import annotations

import dataclasses

from mavlink_bridge import lockstep as ls
from mavlink_bridge.observations import Observation
from mavplan.daemon.comms_link import LockstepComms
from mavplan.daemon.store import ObservationStore
from mission_planner.scenario import CommsConfig, Scenario, load_scenario


def _comms(**kw: object) -> tuple[Scenario, LockstepComms]:
    sc = dataclasses.replace(load_scenario("small"), comms=CommsConfig(**kw))  # type: ignore[arg-type]
    return sc, LockstepComms(sc, seed=0)


def _step(sc: Scenario, agent: int, k: int, t: float, state: int, total: int) -> ls.Step:
    u = sc.fleet.uavs[agent - 1]
    nxt = (u.start[0] + 1, u.start[1]) if state == ls.STATE_FLYING else (-1, -1)
    return ls.Step(k, t, state, u.start, nxt, total, agent)


def _obs(agent: int, seq: int, t: float) -> Observation:
    return Observation(agent, seq, int(round(t * 1000)), (((0, 0), False),))


def test_a_report_arrives_after_the_latency_of_simulated_time() -> None:
    sc, c = _comms(latency_s=2.0)
    for a in (1, 2, 3):
        c.post_step(a, _step(sc, a, 0, 0.0, ls.STATE_GROUND, 1))
    c.share(1, _obs(1, 0, 0.0))
    store = ObservationStore()
    assert c.step_ready(2, _step(sc, 2, 0, 0.0, ls.STATE_GROUND, 1), store)  # nothing due
    assert c.release(1) == []
    assert c.next_instant(0.0) == 2.0          # the SITL is asked to stop time there
    for a in (1, 2, 3):
        c.post_step(a, _step(sc, a, 1, 2.0, ls.STATE_FLYING, 1))
    assert sorted(r for r, _ in c.release(1)) == [2, 3]
    later = _step(sc, 2, 1, 2.0, ls.STATE_FLYING, 1)
    assert not c.step_ready(2, later, store)   # due now, not held yet
    store.add(_obs(1, 0, 0.0))
    assert c.step_ready(2, later, store)


def test_range_zero_delivers_nothing_and_waits_for_nobody() -> None:
    sc, c = _comms(range_m=0.0)
    for a in (1, 2, 3):
        c.post_step(a, _step(sc, a, 0, 0.0, ls.STATE_GROUND, 1))
    c.share(1, _obs(1, 0, 0.0))
    assert c.step_ready(3, _step(sc, 3, 0, 0.0, ls.STATE_GROUND, 1), ObservationStore())
    assert c.release(1) == [] and c.heard(2) == [] and c.heard(3) == []


def test_a_report_waits_for_every_flying_agents_step() -> None:
    sc, c = _comms(latency_s=0.0)
    c.post_step(1, _step(sc, 1, 0, 0.0, ls.STATE_GROUND, 1))
    c.share(1, _obs(1, 0, 0.0))
    store = ObservationStore()
    # agents 2 and 3 have not seen step 0: where they are is not known, nothing decided
    assert not c.step_ready(1, _step(sc, 1, 0, 0.0, ls.STATE_GROUND, 1), store)
    for a in (2, 3):
        c.post_step(a, _step(sc, a, 0, 0.0, ls.STATE_GROUND, 1))
    assert [d.receiver for d in c.heard(2)] == [2]
