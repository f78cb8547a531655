"""The fake link: seeded impairments, virtual-time network, UDP proxy, CLI flags."""

from __future__ import annotations

import argparse
import socket

import pytest

from mavlink_bridge.link import (
    LinkConfig,
    LinkModel,
    SimScheduler,
    UdpLinkProxy,
    add_link_arguments,
    link_config_from_args,
    sim_pair,
)
from mission_planner.errors import InputError


def fates(cfg: LinkConfig, n: int = 2000) -> list[list[float]]:
    m = LinkModel(cfg)
    return [m.transmit(100, i * 0.01) for i in range(n)]


def test_same_seed_same_fates_other_seed_different() -> None:
    cfg = LinkConfig(loss=0.2, dup=0.1, reorder=0.1, latency_ms=5, jitter_ms=3, seed=4)
    assert fates(cfg) == fates(cfg)
    assert fates(cfg) != fates(LinkConfig(**{**cfg.__dict__, "seed": 5}))


def test_rates_close_to_configured() -> None:
    m = LinkModel(LinkConfig(loss=0.2, dup=0.1, reorder=0.1, seed=1))
    for i in range(10000):
        m.transmit(50, float(i))
    s = m.stats
    assert 0.18 < s.dropped / s.sent < 0.22
    assert 0.08 < s.duplicated / (s.sent - s.dropped) < 0.12
    assert 0.08 < s.reordered / (s.sent - s.dropped) < 0.12


def test_latency_and_reorder_delay() -> None:
    m = LinkModel(LinkConfig(latency_ms=20, reorder=1.0, reorder_delay_ms=30))
    assert m.transmit(10, 1.0) == [pytest.approx(1.05)]


def test_bandwidth_serialises_and_drops_when_queue_full() -> None:
    m = LinkModel(LinkConfig(bandwidth_bps=8000, queue_ms=350))  # 1000 bytes/s
    times = [m.transmit(100, 0.0) for _ in range(4)]
    assert [t[0] for t in times] == pytest.approx([0.1, 0.2, 0.3, 0.4])
    assert m.transmit(100, 0.0) == []  # would wait 0.4 s > 0.35 s
    assert m.stats.queue_full == 1


def test_range_limit_uses_positions() -> None:
    pos = {1: (0.0, 0.0), 2: (300.0, 400.0)}
    m = LinkModel(LinkConfig(range_m=600), src=1, dst=2, positions=pos.get)
    assert m.transmit(10, 0.0)
    pos[2] = (600.0, 800.0)
    assert m.transmit(10, 0.0) == []
    assert m.stats.out_of_range == 1


def test_invalid_config_rejected() -> None:
    with pytest.raises(ValueError):
        LinkConfig(loss=1.5)
    with pytest.raises(ValueError):
        LinkConfig(bandwidth_bps=0)


def test_scheduler_runs_in_time_order_and_stops_at_deadline() -> None:
    s = SimScheduler()
    seen: list[tuple[float, str]] = []
    s.call_at(2.0, lambda: seen.append((s.now(), "b")))
    s.call_at(1.0, lambda: seen.append((s.now(), "a")))
    s.call_at(5.0, lambda: seen.append((s.now(), "c")))
    assert not s.run_until(lambda: False, 3.0)
    assert seen == [(1.0, "a"), (2.0, "b")] and s.now() == 3.0


def test_sim_pair_delivers_with_virtual_latency() -> None:
    sched, a, b = sim_pair(LinkConfig(latency_ms=40))
    a.write(b"hello")
    assert b.read(0.01) is None
    assert b.read(1.0) == b"hello"
    assert sched.now() == pytest.approx(0.04)


def test_sim_pair_loss_one_drops_everything() -> None:
    _, a, b = sim_pair(LinkConfig(loss=1.0))
    for _ in range(10):
        a.write(b"x")
    assert b.read(1.0) is None


def _udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(2.0)
    return s


def test_udp_proxy_forwards_both_ways_and_stops() -> None:
    server, client = _udp(), _udp()
    proxy = UdpLinkProxy(("127.0.0.1", 0), server.getsockname(), LinkConfig(latency_ms=5))
    with proxy:
        client.sendto(b"ping", proxy.listen_address)
        data, addr = server.recvfrom(100)
        assert data == b"ping"
        server.sendto(b"pong", addr)
        assert client.recvfrom(100)[0] == b"pong"
    assert proxy.forwarded == 2
    assert proxy._thread is not None and not proxy._thread.is_alive()
    server.close()
    client.close()


def test_udp_proxy_applies_seeded_loss() -> None:
    server, client = _udp(), _udp()
    server.settimeout(0.3)
    with UdpLinkProxy(("127.0.0.1", 0), server.getsockname(), LinkConfig(loss=0.5, seed=3)) as p:
        for i in range(200):
            client.sendto(bytes([i]), p.listen_address)
        got = 0
        try:
            while True:
                server.recvfrom(10)
                got += 1
        except TimeoutError:
            pass
    assert got == p.forward.stats.delivered and 70 < got < 130
    server.close()
    client.close()


def test_cli_flags_to_config() -> None:
    parser = argparse.ArgumentParser()
    add_link_arguments(parser)
    args = parser.parse_args(["--link-loss", "0.2", "--link-dup", "0.1", "--link-reorder", "0.1",
                              "--link-latency-ms", "20", "--link-bandwidth", "57600",
                              "--seed", "9"])
    cfg = link_config_from_args(args)
    assert (cfg.loss, cfg.dup, cfg.reorder, cfg.latency_ms, cfg.bandwidth_bps, cfg.seed) == (
        0.2, 0.1, 0.1, 20.0, 57600.0, 9)
    assert link_config_from_args(parser.parse_args([])).perfect


def test_cli_bad_flag_names_it() -> None:
    parser = argparse.ArgumentParser()
    add_link_arguments(parser)
    with pytest.raises(InputError, match="--link-loss"):
        link_config_from_args(parser.parse_args(["--link-loss", "2"]))


def test_delayed_counts_copies_delivered_later_than_sent() -> None:
    late = LinkModel(LinkConfig(loss=0.2, latency_ms=10.0, seed=1))
    for k in range(200):
        late.transmit(50, k * 0.01)
    assert late.stats.delayed == late.stats.delivered > 0
    prompt = LinkModel(LinkConfig(loss=0.2, seed=1))
    for k in range(200):
        prompt.transmit(50, k * 0.01)
    assert prompt.stats.delayed == 0 and prompt.stats.delivered > 0
