"""The planner settings payload shared over the swarm."""

from __future__ import annotations

import pytest

from mavlink_bridge.planner_share import (
    SIZE,
    PlannerShareDecodeError,
    SharedSettings,
    decode,
    encode,
)
from mission_planner.scenario import PlannerConfig


@pytest.mark.parametrize("config", [
    PlannerConfig(w=0.2),
    PlannerConfig(bound=1.3, criterion="distance", cost="survival", psi=0.7, w_step=0.05),
])
def test_round_trip(config):
    s = SharedSettings(7, 3, config)
    got = decode(encode(s), PlannerConfig())
    assert got == s
    assert len(encode(s)) == SIZE <= 128


def test_search_does_not_travel_and_comes_from_the_receiver():
    got = decode(encode(SharedSettings(1, 1, PlannerConfig(bound=1.2, search="exact"))),
                 PlannerConfig(search="sweep"))
    assert got.config.search == "sweep"


@pytest.mark.parametrize("mutate", [
    lambda b: b[:-1],
    lambda b: bytes([9]) + b[1:],
    lambda b: b[:1] + bytes([0]) + b[2:],          # origin 0
    lambda b: b[:22] + bytes([5]) + b[23:],        # criterion out of range
])
def test_malformed_payloads_are_rejected(mutate):
    data = encode(SharedSettings(2, 4, PlannerConfig(w=0.5)))
    with pytest.raises(PlannerShareDecodeError):
        decode(mutate(data), PlannerConfig())


def test_later_key_orders_by_stamp_then_origin():
    a = SharedSettings(2, 9, PlannerConfig()).key
    b = SharedSettings(3, 1, PlannerConfig()).key
    c = SharedSettings(3, 2, PlannerConfig()).key
    assert a < b < c
