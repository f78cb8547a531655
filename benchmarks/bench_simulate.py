"""`simulate large --w 0.5` to a bounded simulated time, without and with searching ahead.

Both runs fly the same flights (tests/mission_planner/test_simulate_ahead.py); the ratio
of their wall times, measured one after the other in this process, is what searching the
next instant's replan on the second core buys. The fleet reaches cell centres together
early in the flight (few instants can be searched ahead), and apart later: the longer
the bound, the larger the share.

Run: `python -m benchmarks simulate` (BENCH_SIMULATE_T simulated seconds, default 120;
about two minutes on a quiet machine). A shared machine inflates both runs; only the
ratio of one run means anything (docs/benchmarks.md).
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import replace

from mission_planner.scenario import load_scenario
from mission_planner.search import warm_up
from mission_planner.simulate import RunConfig, simulate


class _Reached(Exception):
    """The run got to the bound: it is stopped there."""


def _to(bound_s: float, ahead: bool) -> tuple[float, float]:
    """(wall, CPU seconds of this process) to `bound_s` of simulated time."""
    sc = load_scenario("large")
    base = RunConfig.from_scenario(sc)
    cfg = replace(base, planner=replace(base.planner, w=0.5, bound=None))

    def stop(now: float, done: int, total: int) -> None:
        if now > bound_s:
            raise _Reached

    t0, c0 = time.perf_counter(), time.process_time()
    with contextlib.suppress(_Reached):
        simulate(sc, cfg, progress=stop, ahead=ahead)
    return time.perf_counter() - t0, time.process_time() - c0


def run() -> None:
    bound_s = float(os.environ.get("BENCH_SIMULATE_T", "120"))
    warm_up()
    plain, plain_cpu = _to(bound_s, ahead=False)
    early, early_cpu = _to(bound_s, ahead=True)
    print(f"simulate large --w 0.5 to t = {bound_s:g} s: {plain:.1f} s without searching "
          f"ahead, {early:.1f} s with it ({plain / early:.2f}x); CPU {plain_cpu:.1f} s and "
          f"{early_cpu:.1f} s (CPU / wall: {plain_cpu / plain:.2f} and "
          f"{early_cpu / early:.2f}; 2 would be both cores busy)")


if __name__ == "__main__":
    run()
