"""Round-trip estimate and retransmission timeout of a mission transfer (RFC 6298 style).

Why: a fixed 250 ms / 1.5 s timer makes every lost packet on a fast link cost far more
than the round trip. The client measures each answered request (Karn's rule: never from
a re-sent one), keeps SRTT and RTTVAR, and re-sends after RTO = SRTT + 4 RTTVAR, kept
between a floor (the vehicle needs some time to answer) and the mission protocol's
1.5 s ceiling (mavlink.io/en/services/mission.html, "Timeouts and retries"). The first
`free_timeouts` (2) timeouts in a row re-send at the same RTO (on a radio link that loses a
fifth of the packets each way, one exchange in three fails and two in a row are common:
they say nothing about congestion); each further timeout in a row doubles it (backoff)
until an answer arrives, so a dead link is never flooded.
docs/protocol.md describes the timing.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RttEstimator"]

_ALPHA = 0.125   # RFC 6298 gain for SRTT
_BETA = 0.25     # ... and for RTTVAR
_K = 4.0
_MAX_BACKOFF = 6


@dataclass
class RttEstimator:
    """SRTT / RTTVAR of one link and the retransmission timeout they give.

    Parameters
    ----------
    initial : RTO before the first measurement (seconds).
    floor, ceiling : bounds of the RTO (seconds); the backed-off RTO never exceeds ceiling.
    free_timeouts : timeouts in a row re-sent at the same RTO before the backoff starts.
    """

    initial: float = 0.25
    floor: float = 0.05
    ceiling: float = 1.5
    free_timeouts: int = 2
    srtt: float | None = None
    rttvar: float = 0.0
    timeouts: int = 0
    """Timeouts in a row since the last answer."""
    samples: int = 0

    @property
    def backoff(self) -> int:
        """Doublings of the RTO: none for the first `free_timeouts`, one per further one."""
        return min(max(0, self.timeouts - self.free_timeouts), _MAX_BACKOFF)

    def sample(self, rtt: float) -> None:
        """Add one measured round trip (seconds); ends any backoff."""
        rtt = max(0.0, rtt)
        if self.srtt is None:
            self.srtt, self.rttvar = rtt, rtt / 2
        else:
            self.rttvar = (1 - _BETA) * self.rttvar + _BETA * abs(self.srtt - rtt)
            self.srtt = (1 - _ALPHA) * self.srtt + _ALPHA * rtt
        self.timeouts = 0
        self.samples += 1

    def timed_out(self) -> None:
        """A re-send was needed (from the third in a row on, the RTO doubles)."""
        self.timeouts = min(self.timeouts + 1, _MAX_BACKOFF + self.free_timeouts)

    def answered(self) -> None:
        """The peer answered (even if the answer gives no clean sample): stop backing off."""
        self.timeouts = 0

    @property
    def base(self) -> float:
        """RTO without backoff."""
        rto = self.initial if self.srtt is None else self.srtt + _K * self.rttvar
        return min(self.ceiling, max(self.floor, rto))

    @property
    def rto(self) -> float:
        """Seconds to wait for an answer before re-sending."""
        return min(self.ceiling, self.base * (2 ** self.backoff))
