"""The swarm link in the in-process simulation (`[comms]`, mission_planner/comms.py)."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import pytest

from mission_planner.comms import hop_counts
from mission_planner.errors import ScenarioError
from mission_planner.scenario import (
    CommsConfig,
    PlannerConfig,
    Scenario,
    load_scenario,
    parse_scenario,
)
from mission_planner.simulate import RunConfig, RunResult, simulate


def _rows(r: RunResult) -> list[tuple[object, ...]]:
    return [(u.id, tuple(u.path), u.prior_danger_sum, u.posterior_danger_sum, u.replans,
             u.lost) for u in r.uavs]


def _with(sc: Scenario, **kw: object) -> Scenario:
    return dataclasses.replace(sc, comms=CommsConfig(**kw))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def small() -> Scenario:
    return load_scenario("small")


def test_hops_direct_and_relayed() -> None:
    pos = {1: (0.0, 0.0), 2: (90.0, 0.0), 3: (180.0, 0.0), 4: (1000.0, 0.0)}
    assert hop_counts(1, pos, 100.0, relay=False) == {2: 1}
    assert hop_counts(1, pos, 100.0, relay=True) == {2: 1, 3: 2}
    assert hop_counts(1, pos, 0.0, relay=True) == {}
    assert hop_counts(1, pos, math.inf, relay=False) == {2: 1, 3: 1, 4: 1}


@pytest.mark.parametrize("cfg", [RunConfig(PlannerConfig(bound=1.3)),
                                 RunConfig(PlannerConfig(w=1.0)),
                                 RunConfig(PlannerConfig(w=0.5), lethal=True, seed=4)])
def test_infinite_range_no_latency_is_perfect_communication(small: Scenario,
                                                             cfg: RunConfig) -> None:
    assert _rows(simulate(_with(small, range_m=math.inf), cfg)) == _rows(simulate(small, cfg))


def _flights(r: RunResult) -> list[tuple[object, ...]]:
    """What each UAV did and believed (the posterior pools the whole fleet's knowledge)."""
    return [(u.id, tuple(u.path), u.prior_danger_sum, u.replans) for u in r.uavs]


def _solo_flights(sc: Scenario, cfg: RunConfig) -> list[tuple[object, ...]]:
    out = []
    for u in sc.fleet.uavs:
        alone = dataclasses.replace(sc, fleet=dataclasses.replace(sc.fleet, uavs=(u,)))
        out += _flights(simulate(alone, cfg))
    return out


@pytest.mark.parametrize("kw", [{"range_m": 0.0}, {"loss": 1.0},
                                {"latency_s": 1e5}])
def test_nobody_hears_anybody_is_each_uav_alone(small: Scenario, kw: dict[str, float]) -> None:
    cfg = RunConfig(PlannerConfig(bound=1.3))
    got = simulate(_with(small, **kw), cfg)
    assert _flights(got) == _solo_flights(small, cfg)


def test_partial_range_is_neither_end(small: Scenario) -> None:
    """Range 0 and infinite range are the two ends; 150 m (about 4 cells) is between."""
    cfg = RunConfig(PlannerConfig(w=1.0))
    mid = _flights(simulate(_with(small, range_m=150.0), cfg))
    assert mid != _flights(simulate(small, cfg))
    assert mid != _solo_flights(small, cfg)


def test_latency_changes_the_flights(small: Scenario) -> None:
    cfg = RunConfig(PlannerConfig(w=1.0))
    late = simulate(_with(small, latency_s=20.0), cfg)
    assert _rows(late) != _rows(simulate(small, cfg))
    assert _rows(late) == _rows(simulate(_with(small, latency_s=20.0), cfg))


def test_loss_with_recovery_is_seeded(small: Scenario) -> None:
    sc = _with(small, loss=0.5, recovery=True, retry_s=2.0)
    a = simulate(sc, RunConfig(PlannerConfig(w=1.0), seed=3))
    assert _rows(a) == _rows(simulate(sc, RunConfig(PlannerConfig(w=1.0), seed=3)))
    lossy = simulate(_with(small, loss=0.5), RunConfig(PlannerConfig(w=1.0), seed=3))
    assert _rows(a) != _rows(lossy)


SMALL_TOML = """name = "c"
[grid]
nx = 6
ny = 5
cell_size_m = 20.0
origin_lat = 47.0
origin_lon = 8.0
[threat]
n_hostile = 1
agents = [[3, 3]]
[fleet]
altitude_m = 50.0
speed_mps = 10.0
[[fleet.uav]]
id = 1
start = [0, 0]
goal = [5, 4]
"""


def test_comms_table_is_read() -> None:
    doc = tomllib.loads(SMALL_TOML + '[comms]\nrange_m = 250.0\nrelay = true\nlatency_s = 2\n'
                        'loss = 0.1\nrecovery = true\nretry_s = 0.5\n')
    sc = parse_scenario(doc, "c.toml")
    assert sc.comms == CommsConfig(250.0, True, 2.0, 0.1, True, 0.5)
    assert parse_scenario(tomllib.loads(SMALL_TOML), "c.toml").comms is None
    inf = parse_scenario(tomllib.loads(SMALL_TOML + '[comms]\nrange_m = "inf"\n'), "c.toml")
    assert inf.comms is not None and math.isinf(inf.comms.range_m)


@pytest.mark.parametrize("line, field", [("range_m = -1", "comms.range_m"),
                                         ("latency_s = -2", "comms.latency_s"),
                                         ("loss = 1.5", "comms.loss"),
                                         ("relay = 1", "comms.relay"),
                                         ("recovery = 'yes'", "comms.recovery"),
                                         ("retry_s = 0", "comms.retry_s"),
                                         ("range = 3", "comms.range")])
def test_bad_comms_field_is_named(line: str, field: str) -> None:
    with pytest.raises(ScenarioError, match=f"c.toml: {field}"):
        parse_scenario(tomllib.loads(SMALL_TOML + "[comms]\n" + line + "\n"), "c.toml")


def test_a_messages_fate_does_not_depend_on_what_was_sent_before() -> None:
    from mission_planner.comms import CommsLink

    pos = {1: (0.0, 0.0), 2: (50.0, 0.0), 3: (100.0, 0.0)}
    cfg = CommsConfig(loss=0.5)
    alone = CommsLink(cfg, seed=7).send(1.0, 1, [2, 3], pos, message=5)
    busy = CommsLink(cfg, seed=7)
    for m in range(5):
        busy.send(0.5, 2, [1, 3], pos, message=m)
    assert busy.send(1.0, 1, [2, 3], pos, message=5) == alone
    fates = {a.delivered for m in range(40) for a in busy.send(1.0, 1, [2, 3], pos, message=m)}
    assert fates == {True, False}
