"""The swarm link of the in-process simulation: who hears an observation, and when.

A scenario's `[comms]` table (docs/scenario.md) limits the perfect communication of
docs/model.md, section 7: an observation reaches only the UAVs within `range_m` metres of its
sender (with `relay`, also those reached through a chain of UAVs each within range of the
next), `latency_s` seconds after it was sent per hop, and each hop loses it with
probability `loss`. Without `recovery` a lost (or out of range) message is gone; with it,
the sender tries that receiver again every `retry_s` seconds until it gets through, as
the daemon's digests do.

Positions are metres in the grid frame. A message's fate is one draw keyed by (run seed,
sender, the sender's message number, receiver, attempt), not a stream: it does not depend
on the order in which messages are sent, so the daemon's lockstep loop, whose agents send
concurrently, draws exactly what the in-process simulation draws (mavplan/daemon/
comms_link.py), and the lethal-mode draws of a run are the same with and without a link.
"""

from __future__ import annotations

import hashlib
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mission_planner.scenario import CommsConfig

__all__ = ["Attempt", "CommsLink", "fate_draw", "hop_counts"]

Position = tuple[float, float]


@dataclass(frozen=True)
class Attempt:
    """The outcome of sending one message to one receiver."""

    receiver: int
    delivered: bool
    arrival_s: float  # when it arrives (if delivered)


def hop_counts(sender: int, positions: Mapping[int, Position], range_m: float,
               relay: bool) -> dict[int, int]:
    """Hops from `sender` to every UAV it can reach (direct only, unless `relay`).

    Parameters
    ----------
    sender : the sending UAV's id (a key of `positions`)
    positions : the UAVs that take part in the link, id -> (x, y) metres
    range_m : link range; 0 means nobody hears anybody, inf everybody
    relay : let UAVs in range pass the message on (multi-hop, breadth first)

    Returns
    -------
    dict
        receiver id -> number of hops (>= 1); the sender itself is not included.
    """
    if range_m <= 0.0 or sender not in positions:
        return {}
    ids = sorted(positions)
    xy = np.array([positions[i] for i in ids], dtype=np.float64).reshape(-1, 2)
    if math.isinf(range_m):
        near = np.ones((len(ids), len(ids)), dtype=bool)
    else:
        d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
        near = d <= range_m
    np.fill_diagonal(near, False)
    src = ids.index(sender)
    hops = np.full(len(ids), -1, dtype=np.int64)
    hops[src] = 0
    frontier = np.zeros(len(ids), dtype=bool)
    frontier[src] = True
    level = 0
    while frontier.any():
        level += 1
        reached = near[frontier].any(axis=0) & (hops < 0)
        hops[reached] = level
        frontier = reached if relay else np.zeros_like(reached)
    return {ids[k]: int(h) for k, h in enumerate(hops) if h > 0}


_KEY = struct.Struct("<qqqqq")


def fate_draw(seed: int, sender: int, message: int, receiver: int, attempt: int) -> float:
    """The uniform [0, 1) draw that decides whether one attempt of one message is lost.

    Parameters
    ----------
    seed : the run's seed
    sender, receiver : UAV ids
    message : the sender's message number (its n-th sensor report, from 0)
    attempt : 0 for the first try, then 1, 2, ... (with recovery)

    Returns
    -------
    float
        a draw in [0, 1), the same for the same arguments on every machine.
    """
    digest = hashlib.blake2b(_KEY.pack(seed, sender, message, receiver, attempt),
                             digest_size=8, person=b"mavplan-comms").digest()
    return int.from_bytes(digest, "little") / 2.0 ** 64


class CommsLink:
    """Seeded delivery decisions for one run."""

    def __init__(self, config: CommsConfig, seed: int) -> None:
        self.config = config
        self.seed = seed

    def send(self, now: float, sender: int, receivers: list[int],
             positions: Mapping[int, Position], message: int = 0,
             attempt: int = 0) -> list[Attempt]:
        """Try to deliver one message from `sender` to each receiver (in id order).

        Parameters
        ----------
        now : the send time, seconds
        sender : the sending UAV's id
        receivers : the UAVs to reach
        positions : every UAV in the swarm at `now`, id -> (x, y) metres
        message : the sender's message number (keys the loss draws)
        attempt : which try this is (keys the loss draws)

        Returns
        -------
        list of Attempt
            one per receiver, in id order.
        """
        c = self.config
        hops = hop_counts(sender, positions, c.range_m, c.relay)
        out: list[Attempt] = []
        for r in sorted(receivers):
            h = hops.get(r)
            if h is None:
                out.append(Attempt(r, False, math.inf))
                continue
            ok = c.loss <= 0.0 or (fate_draw(self.seed, sender, message, r, attempt)
                                   >= 1.0 - (1.0 - c.loss) ** h)
            out.append(Attempt(r, ok, now + h * c.latency_s if ok else math.inf))
        return out

    def retry_at(self, now: float) -> float | None:
        """When a message that did not get through is tried again (None: never)."""
        return now + self.config.retry_s if self.config.recovery else None
