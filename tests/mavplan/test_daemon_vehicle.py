"""When the agent gives a silent vehicle up (no sockets)."""

from __future__ import annotations

from mavplan.daemon.vehicle import HEARTBEAT_LOST_S, heartbeat_lost


def test_a_real_time_vehicle_is_lost_after_the_deadline() -> None:
    assert not heartbeat_lost(HEARTBEAT_LOST_S - 0.1, 1.0)
    assert heartbeat_lost(HEARTBEAT_LOST_S + 0.1, 1.0)


def test_a_slow_simulator_gets_a_longer_deadline() -> None:
    # a SITL at a third of real time beats every 3 wall seconds: not lost after 5 s
    assert not heartbeat_lost(5.0, 1 / 3)
    assert heartbeat_lost(3 * HEARTBEAT_LOST_S + 0.1, 1 / 3)


def test_a_fast_or_stopped_clock_keeps_bounds() -> None:
    assert heartbeat_lost(HEARTBEAT_LOST_S + 0.1, 20.0)    # wall deadline, not 20x shorter
    assert heartbeat_lost(10 * HEARTBEAT_LOST_S + 0.1, 0.0)  # stretched at most 10x
