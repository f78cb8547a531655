"""Batch sizing of run_campaign: batches grow until each takes about MIN_BATCH_S."""

from __future__ import annotations

from typing import Any

from mavplan.experiments.engines import MIN_BATCH_S, run_campaign
from mavplan.experiments.spec import ScenarioSource
from mavplan.experiments.tasks import Task


class _Recorder:
    """An engine that runs nothing: each task 'took' `per_task_s` (as a worker reports)."""

    workers = 1

    def __init__(self, per_task_s: float) -> None:
        self.per_task_s = per_task_s
        self.sizes: list[int] = []
        self.closed = False

    def submit(self, batch: list[Task]) -> Any:
        self.sizes.append(len(batch))
        return (len(self.sizes), len(batch))

    def wait_any(self, futures: set[Any]) -> tuple[set[Any], set[Any]]:
        first = min(futures)
        return {first}, futures - {first}

    def result(self, future: Any) -> tuple[list[dict[str, Any]], float]:
        return [{"task": "x"}] * future[1], future[1] * self.per_task_s

    def close(self, cancel: bool = False) -> None:
        self.closed = True


def _tasks(n: int) -> list[Task]:
    src = ScenarioSource(label="s", toml_text="name = 's'")
    return [Task(src, (), seed) for seed in range(n)]


def test_short_tasks_are_batched_to_the_floor() -> None:
    eng = _Recorder(per_task_s=0.004)   # 25 such tasks make 0.1 s
    seen: list[int] = []
    assert run_campaign(_tasks(2000), eng, lambda rows, n: seen.append(n)) == 2000
    assert sum(seen) == 2000 and eng.closed
    assert eng.sizes[0] == 1                                  # nothing measured yet
    # all but the last few batches (kept small so that the workers finish together)
    # take at least the floor
    in_full = sum(s for s in eng.sizes if s * eng.per_task_s >= MIN_BATCH_S - 1e-9)
    assert in_full >= 0.9 * 2000


def test_long_tasks_run_one_per_batch() -> None:
    eng = _Recorder(per_task_s=2.0)
    run_campaign(_tasks(20), eng, lambda rows, n: None)
    assert set(eng.sizes) == {1}


class _Kinds(_Recorder):
    """Tasks whose cost depends on their factor level: `slow` ones take 4x."""

    def __init__(self) -> None:
        super().__init__(per_task_s=0.5)
        self.batches: list[list[Task]] = []

    def submit(self, batch: list[Task]) -> Any:
        self.batches.append(batch)
        return super().submit(batch) + (sum(self._cost(t) for t in batch),)

    @staticmethod
    def _cost(task: Task) -> float:
        return 2.0 if task.level("mode") == "slow" else 0.5

    def result(self, future: Any) -> tuple[list[dict[str, Any]], float]:
        return [{"task": "x"}] * future[1], future[2]


def test_the_tail_runs_longest_first() -> None:
    src = ScenarioSource(label="s", toml_text="name = 's'")
    tasks = [Task(src, (("mode", "slow" if seed % 3 == 0 else "fast"),), seed)
             for seed in range(40)]
    eng = _Kinds()
    eng.workers = 2
    assert run_campaign(tasks, eng, lambda rows, n: None) == 40
    costs = [_Kinds._cost(t) for b in eng.batches for t in b]
    head, tail = costs[:30], costs[30:]
    assert head == [_Kinds._cost(t) for t in tasks[:30]]     # the campaign's order first
    assert tail == sorted(tail, reverse=True) and 2.0 in tail and 0.5 in tail
    assert sorted(t.seed for b in eng.batches for t in b) == list(range(40))
