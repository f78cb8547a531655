"""Shared fixtures: the repository and ../shared/ (present in CI, maybe not elsewhere).

Tests that read the reference data beside the clone (QGroundControl's own .plan files)
skip where it is missing, saying which file. CI sets MAVPLAN_REQUIRE_SHARED=1 (.ci/run),
which turns that skip into a failure: a missing file or a moved folder cannot pass there.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]  # the mavplan plugin's own tests run user projects

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REQUIRE_SHARED = "MAVPLAN_REQUIRE_SHARED"


def pytest_configure(config: pytest.Config) -> None:
    """Compile the search kernels into numba's on-disk cache once, before any test runs.

    In a fresh clone (CI) the cache is empty: without this, every process the first tests
    start (daemons, campaign workers, both xdist workers) compiles the same kernels at the
    same time, about 25 s of CPU each on a 2-core machine. Under xdist only the controller
    does it (its workers start afterwards and load the cache)."""
    if hasattr(config, "workerinput"):
        return
    from mission_planner.search import kernels_cached, warm_up

    if not kernels_cached():
        warm_up()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Slow (end-to-end) tests first, in collection order otherwise: under
    `-n 2 --dist loadgroup` (make test: each worker takes the next test, or the next
    `xdist_group` of tests, when it is free) the long ones start early and the short ones
    fill the gaps, so no long test is left to run alone at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


def need_shared(path: Path) -> Path:
    """path if it exists; else skip (or fail, with MAVPLAN_REQUIRE_SHARED=1) naming it."""
    if path.exists():
        return path
    why = f"{path} not present (reference data lives in shared/ beside the clone)"
    if os.environ.get(REQUIRE_SHARED, "") not in ("", "0"):
        pytest.fail(f"{REQUIRE_SHARED} is set but {why}", pytrace=False)
    pytest.skip(why)


@pytest.fixture
def shared_dir() -> Path:
    return need_shared(SHARED)


@pytest.fixture
def shared_file() -> Callable[[str], Path]:
    """shared_file("data/qgc/x.plan"): that file of ../shared/, or skip / fail naming it."""
    return lambda rel: need_shared(SHARED / rel)


def free_udp_port() -> int:
    """A UDP port of 127.0.0.1 that was free a moment ago (bound and released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    """A TCP port of 127.0.0.1 that was free a moment ago (bound and released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_block(n: int, tries: int = 50) -> int:
    """A base port P with P..P+n-1 free (bound and released at once)."""
    for _ in range(tries):
        base = free_udp_port()
        if base + n > 65535:
            continue
        socks = []
        try:
            for p in range(base, base + n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free block of UDP ports")
