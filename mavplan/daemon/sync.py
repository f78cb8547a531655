"""Swarm sync of one agent: digests, resends, peer liveness, convergence. No sockets.

Every agent periodically tells its peers what it holds (a digest: per observer, the
contiguous prefix and the count of reports held). A peer's digest is answered with the
reports it lacks, to that peer only: each observer's own agent answers for its reports,
and for an observer whose agent has gone silent the live agent with the lowest id does,
so a digest brings each missing report once. The caller sends what `on_digest` returns;
this class never touches a link. See docs/loop.md, "Swarm".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mavlink_bridge import lockstep as ls
from mavlink_bridge.observations import Observation
from mavplan.daemon.store import ObservationStore

PEER_SILENT_S = 3.0         # a peer without digests for this long is taken as gone
PEER_GONE_S = 10.0          # ... and for this long as gone for good (failed, crashed)
RESEND_LIMIT = 32           # observations resent in answer to one digest
DIGEST_PERIOD_S = 0.5

Held = dict[int, tuple[int, int]]   # observer -> (contiguous prefix, held count)


@dataclass(frozen=True)
class Resend:
    """Observations to send to one peer (its agent id)."""

    peer: int
    observations: list[Observation] = field(default_factory=list)


@dataclass
class _Peer:
    seen: float
    held: Held
    finished: bool


class SwarmSync:
    """What one agent knows about its peers' holdings; decides what to send to whom."""

    def __init__(self, me: int, store: ObservationStore, silent_s: float = PEER_SILENT_S,
                 resend_limit: int = RESEND_LIMIT, gone_s: float = PEER_GONE_S) -> None:
        self.me = me
        self.store = store
        self.silent_s = silent_s
        self.gone_s = gone_s
        self.resend_limit = resend_limit
        self.last_digest = -1e18
        self._peers: dict[int, _Peer] = {}

    def digest(self, now: float, finished: bool = False) -> ls.Digest:
        """The digest to broadcast now (and remember when)."""
        self.last_digest = now
        return ls.Digest(self.me, self.store.digest(), finished)

    def digest_due(self, now: float, period: float = DIGEST_PERIOD_S) -> bool:
        return now - self.last_digest > period

    def live(self, now: float) -> set[int]:
        """Peers heard from within `silent_s`, and this agent."""
        return {s for s, p in self._peers.items() if now - p.seen < self.silent_s} | {self.me}

    def on_digest(self, d: ls.Digest, now: float) -> Resend | None:
        """Record a peer's digest; what to resend to it (None if nothing)."""
        if d.sender == self.me:
            return None
        held = {o: (n, c) for o, n, c in d.held}
        self._peers[d.sender] = _Peer(now, held, d.finished)
        live = self.live(now)
        answer_for_silent = self.me == min(live - {d.sender})
        mine: list[Observation] = []
        for obs in self.store.missing_for(held, limit=self.resend_limit * 4):
            if obs.observer == self.me or (obs.observer not in live and answer_for_silent):
                mine.append(obs)
            if len(mine) >= self.resend_limit:
                break
        return Resend(d.sender, mine) if mine else None

    def converged(self, since: float, now: float) -> bool:
        """Every peer holds exactly what this agent holds: a live peer by a digest sent
        since `since`, a silent one by its last digest; only a peer silent for `gone_s`
        (failed or crashed long ago) no longer counts.

        A peer silent for a few seconds is not excused: the link may only be dropping
        its digests, and its last digest is the only evidence of what it holds. A peer
        that left after matching still counts as matched.
        """
        mine = {o: (n, c) for o, n, c in self.store.digest()}
        return all(now - p.seen >= self.gone_s
                   or (p.held == mine and (p.seen > since or now - p.seen >= self.silent_s))
                   for p in self._peers.values())

    def peers_finished(self, now: float) -> bool:
        """Every live peer's last digest says its vehicle is done (or lost)."""
        return all(p.finished for p in self._peers.values() if now - p.seen < self.silent_s)


__all__ = ["DIGEST_PERIOD_S", "PEER_GONE_S", "PEER_SILENT_S", "Resend", "SwarmSync"]
