"""Start and stop `mavplan sitl` and `mavplan replan` processes on free loopback ports."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavplan.procs import free_port_blocks, stop_process

PY = [sys.executable, "-m", "mavplan"]


def stop(proc: subprocess.Popen[Any], sig: int = signal.SIGTERM, grace: float = 10.0) -> None:
    stop_process(proc, sig, grace)


@dataclass
class Loop:
    scenario: str
    tmp: Path
    n: int
    base: int = 0
    swarm: int = 0
    procs: list[subprocess.Popen[Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.base, self.swarm = free_port_blocks(self.n)

    def start_sitl(self, *extra: str) -> subprocess.Popen[Any]:
        log = open(self.tmp / "sitl.log", "a")  # noqa: SIM115 - closed with the process
        p = subprocess.Popen(PY + ["sitl", self.scenario, "--base-port", str(self.base),
                                   "--status-every", "5", *extra],
                             stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        self.procs.append(p)
        return p

    def start_daemon(self, *extra: str, report: str = "report.json",
                     log_name: str = "replan.log") -> subprocess.Popen[Any]:
        log = open(self.tmp / log_name, "a")  # noqa: SIM115
        p = subprocess.Popen(PY + ["-v", "replan", self.scenario, "--connect-base",
                                   str(self.base - 40), "--swarm-port", str(self.swarm),
                                   "--report", str(self.tmp / report), *extra],
                             stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        self.procs.append(p)
        return p

    def report(self, name: str = "report.json") -> dict[str, Any]:
        doc: dict[str, Any] = json.loads((self.tmp / name).read_text())
        return doc

    def close(self) -> None:
        for p in reversed(self.procs):
            stop(p)

    def logs(self) -> str:
        out = []
        for f in [self.tmp / "sitl.log"] + sorted(self.tmp.glob("replan*.log")):
            if f.exists():
                out.append(f"--- {f.name}\n" + f.read_text()[-4000:])
        return "\n".join(out)


def wait_daemon(proc: subprocess.Popen[Any], timeout: float, lp: Loop) -> None:
    """Wait for a daemon process; fail with every process's log if it does not finish."""
    import pytest

    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"daemon did not finish in {timeout} s\n{lp.logs()}")
