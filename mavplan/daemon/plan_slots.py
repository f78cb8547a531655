"""How many agents of one process plan at once (real time, docs/loop.md#planning-slots).

Ten agents that all replan at once on two cores each take five times as long, and the
threads that upload or read the links wait for the interpreter lock behind them. With at
most one planner per core, first come first served, a replan takes about the time of one
search, the waiting agents keep reading their links (and plan with everything learned
meanwhile), and the time from an observation to the mission that uses it shrinks.
"""

from __future__ import annotations

import os
import threading
from collections import deque
from collections.abc import Callable

__all__ = ["PlanSlots", "default_slots"]


def default_slots() -> int:
    """One planner per core."""
    return max(1, os.cpu_count() or 1)


class PlanSlots:
    """A fair (FIFO) counting semaphore whose waiters keep working while they wait."""

    def __init__(self, n: int) -> None:
        if n < 1:
            raise ValueError(f"plan slots {n}: must be at least 1")
        self.n = n
        self._lock = threading.Lock()
        self._free = n
        self._queue: deque[threading.Event] = deque()

    def acquire(self, while_waiting: Callable[[], None],
                stopped: Callable[[], bool] = lambda: False) -> bool:
        """Take a slot, calling `while_waiting()` (it should return within a few ms) until
        it is this caller's turn. False (and no slot held) if `stopped()` first."""
        with self._lock:
            if self._free > 0 and not self._queue:
                self._free -= 1
                return True
            turn = threading.Event()
            self._queue.append(turn)
        while not turn.is_set():
            if stopped():
                with self._lock:
                    if not turn.is_set():
                        self._queue.remove(turn)
                        return False
                self.release()   # handed over just now: pass it on
                return False
            while_waiting()
        return True

    def release(self) -> None:
        """Give the slot to the longest waiter, or back."""
        with self._lock:
            if self._queue:
                self._queue.popleft().set()
            else:
                self._free = min(self._free + 1, self.n)

    @property
    def waiting(self) -> int:
        with self._lock:
            return len(self._queue)
