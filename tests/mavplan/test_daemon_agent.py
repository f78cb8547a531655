"""The agent's hook into a mission transfer's wait, on real UDP sockets (127.0.0.1)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from mavlink_bridge.observations import Observation
from mavplan.daemon.agent import Agent, AgentOptions
from mission_planner.scenario import load_scenario
from mission_planner.simulate import RunConfig
from tests.conftest import free_udp_block


@pytest.fixture
def two_agents() -> Iterator[tuple[Agent, Agent]]:
    """Agents 1 and 2 of `small`, each other's swarm peers; no vehicle behind their links
    (a transfer's wait is called by hand)."""
    sc = load_scenario("small")
    base = free_udp_block(4)
    swarm = {1: ("127.0.0.1", base), 2: ("127.0.0.1", base + 1)}
    agents = [Agent(AgentOptions(
        scenario=sc, index=i, run=RunConfig.from_scenario(sc),
        vehicle_url=f"udpin:127.0.0.1:{base + 2 + i}", swarm_bind=swarm[i + 1],
        swarm_peers={a: p for a, p in swarm.items() if a != i + 1})) for i in (0, 1)]
    try:
        yield agents[0], agents[1]
    finally:
        for a in agents:
            a.close()


def test_a_peer_report_is_learned_while_a_transfer_waits(two_agents: tuple[Agent, Agent]
                                                         ) -> None:
    a, b = two_agents
    obs = Observation(observer=b.agent_id, seq=0, time_ms=500, cells=(((3, 4), False),))
    b.swarm.share(obs)
    hook = a.vehicle.client.while_waiting   # what a waiting upload calls, every slice
    assert hook is not None
    deadline = time.monotonic() + 5.0
    while not a.store.has(obs.observer, obs.seq) and time.monotonic() < deadline:
        hook()
        time.sleep(0.01)
    assert a.store.has(obs.observer, obs.seq)
    assert a.knowledge.dirty   # acted on once the transfer is over: a replan is due
