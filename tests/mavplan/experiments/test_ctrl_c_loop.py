"""Ctrl-C in `run_campaign` is raised between two waits, never inside the pool's own code."""

from __future__ import annotations

import os
import signal
from typing import Any

import pytest

from mavplan.experiments.engines import run_campaign
from tests.mavplan.experiments.test_batching import _Recorder, _tasks


class _SignalsOnce(_Recorder):
    """An engine whose second wait is hit by SIGINT half-way through: the rest of that
    wait must still run (a KeyboardInterrupt inside a real pool's wait or submit can
    leave it half-updated)."""

    def __init__(self) -> None:
        super().__init__(per_task_s=0.01)
        self.waits = 0
        self.finished_waits = 0
        self.cancelled: bool | None = None

    def wait_any(self, futures: set[Any]) -> tuple[set[Any], set[Any]]:
        self.waits += 1
        if self.waits == 2:
            os.kill(os.getpid(), signal.SIGINT)
        got = super().wait_any(futures)
        self.finished_waits += 1
        return got

    def close(self, cancel: bool = False) -> None:
        self.cancelled = cancel


def test_ctrl_c_stops_the_campaign_after_the_wait_it_hit() -> None:
    # Ctrl-C's default handler, as in a terminal (a suite run as a background job has
    # SIGINT ignored, and the campaign then rightly leaves it alone)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        eng = _SignalsOnce()
        handed: list[int] = []
        with pytest.raises(KeyboardInterrupt):
            run_campaign(_tasks(50), eng, lambda rows, n: handed.append(n))
        assert eng.finished_waits == eng.waits == 2   # the interrupted wait ran to its end
        assert eng.cancelled is True                  # the workers were stopped
        assert sum(handed) > 0                        # what finished was handed over
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
