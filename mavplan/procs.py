"""Child processes on loopback: free port blocks, and stopping a child by PID."""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import time
from typing import Any

from mavlink_bridge.udp import udp_port_free


def free_port_blocks(n: int) -> tuple[int, int]:
    """(SITL base port, swarm port) with base+i, base-40+i and swarm+i all free (UDP)."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    for _ in range(200):
        base = rng.randrange(21000, 60000, 100)
        swarm = base + 50
        ports = [base + i for i in range(n)] + [base - 40 + i for i in range(n)] + [
            swarm + i for i in range(n)]
        if all(udp_port_free(p) for p in ports):
            return base, swarm
    raise RuntimeError("no free port block on 127.0.0.1")


def stop_process(proc: subprocess.Popen[Any], sig: int = signal.SIGTERM,
                 grace: float = 5.0) -> None:
    """Send `sig` by PID, then SIGKILL if the child is still there after `grace` seconds."""
    if proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(proc.pid, sig)
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=grace)
