"""Planning slots: at most n planners at once, first come first served."""

from __future__ import annotations

import threading
import time

import pytest

from mavplan.daemon.plan_slots import PlanSlots


def _poll(condition: object, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():  # type: ignore[operator]
            return True
        time.sleep(0.001)
    return False


def test_slots_are_handed_over_in_arrival_order_while_waiters_keep_working() -> None:
    slots = PlanSlots(1)
    assert slots.acquire(lambda: None)
    order: list[int] = []
    worked = [0, 0, 0]

    def waiter(k: int) -> None:
        def work() -> None:
            worked[k] += 1
            time.sleep(0.001)
        assert slots.acquire(work)
        order.append(k)
        slots.release()

    threads = []
    for k in range(3):   # queue up one after the other
        t = threading.Thread(target=waiter, args=(k,))
        t.start()
        threads.append(t)
        assert _poll(lambda k=k: slots.waiting == k + 1)
    slots.release()
    for t in threads:
        t.join(timeout=10.0)
    assert order == [0, 1, 2]
    assert all(n > 0 for n in worked)   # each read its links while it waited


def test_a_stopped_waiter_leaves_the_queue_without_a_slot() -> None:
    slots = PlanSlots(1)
    assert slots.acquire(lambda: None)
    stop = threading.Event()
    got: list[bool] = []
    t = threading.Thread(target=lambda: got.append(
        slots.acquire(lambda: time.sleep(0.001), stop.is_set)))
    t.start()
    assert _poll(lambda: slots.waiting == 1)
    stop.set()
    t.join(timeout=10.0)
    assert got == [False] and slots.waiting == 0
    slots.release()
    assert slots.acquire(lambda: None)    # the slot came back, not lost to the leaver


def test_at_least_one_slot() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        PlanSlots(0)
