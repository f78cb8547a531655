"""Free loopback UDP ports that no other test (thread, process or pytest-xdist worker) holds.

The test binds the port its vehicle sends to only after the fixture has chosen it, so the
port is picked outside the kernel's ephemeral range (a socket bound to port 0 elsewhere can
never be given it) and reserved with an exclusive `flock` on a file named after it in a
shared directory: every process using these fixtures skips ports another one holds. The
lock lives as long as the fixture; the OS drops it if the process dies.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import tempfile
import time
from pathlib import Path

from mavlink_bridge.udp import udp_port_free

__all__ = ["PortReservation", "reserve_ports"]

_LOCK_DIR = Path(tempfile.gettempdir()) / "mavplan-test-ports"
_FALLBACK = (20000, 32000)


def _search_range() -> tuple[int, int]:
    """Ports below the kernel's ephemeral range (Linux: ip_local_port_range)."""
    try:
        lo = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return _FALLBACK
    return (_FALLBACK[0], lo - 1) if lo > _FALLBACK[0] + 2000 else (10000, max(lo - 1, 10500))


class PortReservation:
    """Ports held for one fleet; release() (idempotent) gives them back."""

    def __init__(self, ports: list[int], fds: list[int]) -> None:
        self.ports = ports
        self._fds = fds

    def release(self) -> None:
        fds, self._fds = self._fds, []
        for fd in fds:
            with contextlib.suppress(OSError):
                os.close(fd)


def reserve_ports(n: int, host: str = "127.0.0.1", tries: int = 2000) -> PortReservation:
    """Reserve `n` UDP ports on `host` that are free now and held by no other fixture.

    Parameters
    ----------
    n : int
        How many ports.
    host : str
        The address they must be free on.
    tries : int
        Candidates to try before giving up.

    Returns
    -------
    PortReservation
        The ports, locked until `release()`.

    Raises
    ------
    RuntimeError
        If not enough free ports were found.
    """
    _LOCK_DIR.mkdir(exist_ok=True)
    lo, hi = _search_range()
    rng = random.Random(os.getpid() * 1_000_003 ^ time.monotonic_ns())
    ports: list[int] = []
    fds: list[int] = []
    for _ in range(tries):
        if len(ports) == n:
            return PortReservation(ports, fds)
        port = rng.randint(lo, hi)
        if port in ports:
            continue
        fd = os.open(_LOCK_DIR / f"{port}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if not udp_port_free(port, host):
            os.close(fd)
            continue
        ports.append(port)
        fds.append(fd)
    if len(ports) == n:
        return PortReservation(ports, fds)
    PortReservation(ports, fds).release()
    raise RuntimeError(f"no {n} free UDP ports on {host} in {lo}..{hi}")
