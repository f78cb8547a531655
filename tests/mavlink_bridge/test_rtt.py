"""The RFC 6298-style round-trip estimator behind the mission client's timeouts."""

from __future__ import annotations

import pytest

from mavlink_bridge.rtt import RttEstimator


def test_first_sample_sets_srtt_and_half_rttvar() -> None:
    e = RttEstimator(initial=0.25, floor=0.01, ceiling=1.5)
    assert e.rto == 0.25
    e.sample(0.1)
    assert e.srtt == pytest.approx(0.1) and e.rttvar == pytest.approx(0.05)
    assert e.rto == pytest.approx(0.1 + 4 * 0.05)


def test_smoothing_follows_rfc6298() -> None:
    e = RttEstimator(floor=0.0)
    e.sample(0.1)
    e.sample(0.2)
    assert e.rttvar == pytest.approx(0.75 * 0.05 + 0.25 * 0.1)
    assert e.srtt == pytest.approx(0.875 * 0.1 + 0.125 * 0.2)


def test_floor_and_ceiling_bound_the_timeout() -> None:
    e = RttEstimator(floor=0.05, ceiling=1.5)
    e.sample(0.001)
    assert e.rto == 0.05
    e.sample(5.0)
    assert e.rto == 1.5


def test_backoff_starts_at_the_third_timeout_and_an_answer_ends_it() -> None:
    e = RttEstimator(floor=0.05, ceiling=1.5)
    e.sample(0.01)
    base = e.rto
    e.timed_out()
    e.timed_out()
    assert e.rto == base
    e.timed_out()
    assert e.rto == pytest.approx(2 * base)
    for _ in range(20):
        e.timed_out()
    assert e.rto == 1.5
    e.answered()
    assert e.rto == base
