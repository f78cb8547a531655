"""When a lockstep step may be acknowledged (no sockets)."""

from __future__ import annotations

from mavlink_bridge import lockstep as ls
from mavplan.daemon.stepgate import FINISHED_WAIT_S, LOCKSTEP_LOSS_S, StepGate


def step(n: int, reports: int) -> ls.Step:
    return ls.Step(step=n, time_s=n * 1.0, state=ls.STATE_FLYING, cell=(1, 1),
                   next_cell=(2, 1), total_reports=reports, sysid=1)


def test_waits_for_every_report_the_step_counts() -> None:
    g = StepGate()
    st = step(0, 3)
    assert g.pending(st)
    assert not g.decide(st, held=2, finished=False, now=10.0).act
    assert g.decide(st, held=3, finished=False, now=10.05).act
    g.acknowledged(st)
    assert not g.pending(st) and g.pending(step(1, 3))


def test_asks_for_missing_reports_once_they_seem_lost() -> None:
    g = StepGate()
    st = step(4, 5)
    assert not g.decide(st, held=4, finished=False, now=1.0).ask
    late = g.decide(st, held=4, finished=False, now=1.0 + 2 * LOCKSTEP_LOSS_S)
    assert late.ask and not late.act


def test_a_finished_agent_stops_waiting() -> None:
    g = StepGate()
    st = step(7, 9)
    assert not g.decide(st, held=8, finished=True, now=0.0).act
    assert not g.decide(st, held=8, finished=False, now=FINISHED_WAIT_S + 1).act
    assert g.decide(st, held=8, finished=True, now=FINISHED_WAIT_S + 1).act
