"""Swarm sync decides what to resend to whom, without sockets."""

from __future__ import annotations

from mavlink_bridge import lockstep as ls
from mavlink_bridge.observations import Observation
from mavplan.daemon.store import ObservationStore
from mavplan.daemon.sync import PEER_GONE_S, PEER_SILENT_S, SwarmSync


def _obs(observer: int, seq: int) -> Observation:
    return Observation(observer, seq, seq * 100, (((seq % 5, observer), False),))


def _store(*obs: Observation) -> ObservationStore:
    s = ObservationStore()
    for o in obs:
        s.add(o)
    return s


def test_own_reports_a_peer_lacks_are_resent_to_that_peer() -> None:
    sync = SwarmSync(1, _store(_obs(1, 0), _obs(1, 1), _obs(2, 0)))
    r = sync.on_digest(ls.Digest(2, ((1, 1, 1), (2, 1, 1))), now=10.0)
    assert r is not None and r.peer == 2
    assert [(o.observer, o.seq) for o in r.observations] == [(1, 1)]


def test_a_live_observers_reports_are_left_to_its_agent() -> None:
    sync = SwarmSync(1, _store(_obs(3, 0)))
    sync.on_digest(ls.Digest(3, ((3, 1, 1),)), now=10.0)      # agent 3 is alive
    assert sync.on_digest(ls.Digest(2, ()), now=10.5) is None


def test_lowest_live_agent_answers_for_a_silent_observer() -> None:
    store = _store(_obs(3, 0))
    low, high = SwarmSync(1, store), SwarmSync(4, store)
    r_low = low.on_digest(ls.Digest(2, ()), now=10.0)
    assert r_low is not None and [(o.observer, o.seq) for o in r_low.observations] == [(3, 0)]
    high.on_digest(ls.Digest(1, ((3, 1, 1),)), now=10.0)      # 1 is alive and lower
    assert high.on_digest(ls.Digest(2, ()), now=10.1) is None


def test_nothing_to_resend_when_the_peer_holds_everything() -> None:
    sync = SwarmSync(1, _store(_obs(1, 0)))
    assert sync.on_digest(ls.Digest(2, ((1, 1, 1),)), now=1.0) is None


def test_converged_needs_a_matching_digest_since_the_start() -> None:
    sync = SwarmSync(1, _store(_obs(1, 0)))
    sync.on_digest(ls.Digest(2, ((1, 1, 1),)), now=1.0)
    assert not sync.converged(since=2.0, now=2.5)
    sync.on_digest(ls.Digest(2, ((1, 1, 1),)), now=3.0)
    assert sync.converged(since=2.0, now=3.1)
    sync.on_digest(ls.Digest(2, ()), now=3.2)
    assert not sync.converged(since=2.0, now=3.3)


def test_silent_peers_do_not_block_the_end() -> None:
    sync = SwarmSync(1, _store(_obs(1, 0)))
    sync.on_digest(ls.Digest(2, (), finished=False), now=1.0)
    assert not sync.peers_finished(now=1.5)
    assert sync.peers_finished(now=1.0 + PEER_SILENT_S + 0.1)


def test_a_peer_silent_when_the_final_sync_starts_is_not_taken_as_converged() -> None:
    # the bad-links chaos flake: agent 2's digests were all lost for PEER_SILENT_S, and
    # its last one shows it lacks agent 1's two last reports; agent 1 must not leave
    # at once, but wait and answer agent 2's next digest
    sync = SwarmSync(1, _store(_obs(1, 0), _obs(1, 1), _obs(1, 2)))
    sync.on_digest(ls.Digest(2, ((1, 1, 1),)), now=1.0)
    start = 1.0 + PEER_SILENT_S + 0.1
    assert not sync.converged(since=start, now=start)
    r = sync.on_digest(ls.Digest(2, ((1, 1, 1),)), now=start + 0.2)
    assert r is not None and [(o.observer, o.seq) for o in r.observations] == [(1, 1), (1, 2)]
    assert not sync.converged(since=start, now=start + 0.3)
    sync.on_digest(ls.Digest(2, ((1, 3, 3),)), now=start + 0.4)
    assert sync.converged(since=start, now=start + 0.5)


def test_a_peer_gone_silent_holding_more_keeps_this_agent_waiting() -> None:
    # agent 2 left (or its digests are lost) while holding reports this agent lacks
    sync = SwarmSync(1, _store(_obs(2, 0)))
    start = 5.0
    sync.on_digest(ls.Digest(2, ((2, 3, 3),)), now=start + 0.1)
    later = start + 0.1 + PEER_SILENT_S + 0.1
    assert not sync.converged(since=start, now=later)


def test_a_peer_gone_for_good_long_before_the_end_does_not_block_it() -> None:
    # agent 2 failed to start (or crashed) long ago, lacking agent 1's reports
    sync = SwarmSync(1, _store(_obs(1, 0), _obs(1, 1)))
    sync.on_digest(ls.Digest(2, ()), now=1.0)
    start = 1.0 + PEER_SILENT_S + 1.0                               # silent, maybe not gone
    sync.on_digest(ls.Digest(3, ((1, 2, 2),)), now=start + 0.1)
    assert not sync.converged(since=start, now=start + 0.2)
    sync.on_digest(ls.Digest(3, ((1, 2, 2),)), now=1.0 + PEER_GONE_S)
    assert sync.converged(since=start, now=1.0 + PEER_GONE_S + 0.1)  # gone for good


def test_a_peer_that_matched_and_then_left_still_counts_as_converged() -> None:
    sync = SwarmSync(1, _store(_obs(1, 0)))
    start = 5.0
    sync.on_digest(ls.Digest(2, ((1, 1, 1),)), now=start + 0.1)     # 2 matches, then leaves
    sync.on_digest(ls.Digest(3, ()), now=start + 1.0)               # 3 still lacks 1:0
    later = start + 0.1 + PEER_SILENT_S + 0.1
    assert not sync.converged(since=start, now=later)
    sync.on_digest(ls.Digest(3, ((1, 1, 1),)), now=later)
    assert sync.converged(since=start, now=later + 0.1)


def test_peers_finished_from_their_digests() -> None:
    sync = SwarmSync(1, ObservationStore())
    sync.on_digest(ls.Digest(2, (), finished=True), now=1.0)
    sync.on_digest(ls.Digest(3, (), finished=False), now=1.0)
    assert not sync.peers_finished(now=1.1)
    sync.on_digest(ls.Digest(3, (), finished=True), now=1.2)
    assert sync.peers_finished(now=1.3)


def test_finished_flag_survives_encoding() -> None:
    d = ls.Digest(2, ((1, 4, 5),), finished=True)
    assert [ls.decode(p) for p in ls.encode_digests(d)] == [d]


def test_digest_due_after_the_period() -> None:
    sync = SwarmSync(1, ObservationStore())
    sync.digest(now=5.0)
    assert not sync.digest_due(5.2) and sync.digest_due(5.6)
