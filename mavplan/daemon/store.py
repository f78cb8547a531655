"""What an agent has heard: every observation once, and a durable log of it.

The store keys observations by (observer, seq), so a report that arrives twice (own
vehicle and swarm, or a digest resend) counts once; `contiguous(observer)` is what an
agent advertises in its digests. The state log is JSON lines, one record per event,
fsync'd before the agent acts on it, so that a daemon killed with SIGKILL restarts with
everything it knew.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_bridge.observations import Observation
from mission_planner.errors import InputError

log = logging.getLogger(__name__)


@dataclass
class _PerObserver:
    seqs: dict[int, Observation] = field(default_factory=dict)
    prefix: int = 0  # seqs 0..prefix-1 all held


class ObservationStore:
    def __init__(self) -> None:
        self._by: dict[int, _PerObserver] = {}
        self.total = 0

    def add(self, obs: Observation) -> bool:
        """True if it was not held before."""
        per = self._by.setdefault(obs.observer, _PerObserver())
        if obs.seq in per.seqs:
            return False
        per.seqs[obs.seq] = obs
        while per.prefix in per.seqs:
            per.prefix += 1
        self.total += 1
        return True

    def has(self, observer: int, seq: int) -> bool:
        per = self._by.get(observer)
        return per is not None and seq in per.seqs

    def contiguous(self, observer: int) -> int:
        per = self._by.get(observer)
        return per.prefix if per else 0

    def observers(self) -> list[int]:
        return sorted(self._by)

    def held(self, observer: int) -> int:
        per = self._by.get(observer)
        return len(per.seqs) if per else 0

    def digest(self) -> tuple[tuple[int, int, int], ...]:
        """(observer, contiguous prefix, held count) per observer."""
        return tuple((o, self.contiguous(o), self.held(o)) for o in self.observers())

    def missing_for(self, held: dict[int, tuple[int, int]], limit: int) -> list[Observation]:
        """Observations a peer may lack, given its (prefix, count) per observer: all above
        its prefix, for the observers where it holds fewer than this store (at most
        `limit`)."""
        out: list[Observation] = []
        for o in self.observers():
            prefix, count = held.get(o, (0, 0))
            per = self._by[o]
            if count >= len(per.seqs) and prefix >= per.prefix:
                continue
            for seq in sorted(s for s in per.seqs if s >= prefix):
                out.append(per.seqs[seq])
                if len(out) >= limit:
                    return out
        return out

    def __iter__(self) -> Iterator[Observation]:
        for o in self.observers():
            per = self._by[o]
            for seq in sorted(per.seqs):
                yield per.seqs[seq]


class StateLogError(Exception):
    """The state log cannot be written (a full or read-only disk): the agent stops acting
    on what it could not record."""


class StateLog:
    """Append-only JSON lines with fsync; replayed on start.

    A record is written whole or not at all: a write that fails (a full disk) is cut back
    to the last whole record before StateLogError is raised, so the log never holds half
    a record and a restart resumes from everything acknowledged before. A log that a
    crash left ending in half a record (never fsync'd, so never acknowledged) is cut
    back to its last whole record when it is opened (`_cut_half_record`), so the next
    record starts a line of its own instead of being glued to the cut one and lost with
    it at the next replay.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as exc:
            raise InputError(f"--state {path.parent}: cannot write {path.name}: "
                             f"{exc.strerror or exc}") from None
        self._size = os.fstat(self._fd).st_size
        self.records = 0
        self._cut_half_record()

    def _cut_half_record(self) -> None:
        """End the log on a whole line, as `replay` read it: a last line without its
        newline that is a whole record (only the newline was lost) gets its newline; one
        that is not (replay skipped it) is cut off."""
        if self._size == 0:
            return
        with open(self.path, "rb") as fh:
            fh.seek(self._size - 1)
            if fh.read(1) == b"\n":
                return
            # the cut record is at most as long as the file: find the newline before it
            keep = 0
            end = self._size
            while end > 0 and keep == 0:
                start = max(0, end - 65536)
                fh.seek(start)
                chunk = fh.read(end - start)
                nl = chunk.rfind(b"\n")
                if nl >= 0:
                    keep = start + nl + 1
                end = start
            fh.seek(keep)
            tail = fh.read()
        try:
            if _record(tail.decode("utf-8", "replace")) is not None:
                os.write(self._fd, b"\n")
                os.fsync(self._fd)
                self._size += 1
                return
            log.warning("%s: the last record was cut by a crash (%d bytes); removed",
                        self.path, self._size - keep)
            os.ftruncate(self._fd, keep)
        except OSError as exc:
            raise InputError(f"--state {self.path.parent}: cannot write {self.path.name}: "
                             f"{exc.strerror or exc}") from None
        self._size = keep

    def append(self, record: dict[str, Any]) -> None:
        data = (json.dumps(record, separators=(",", ":")) + "\n").encode("utf-8")
        try:
            written = os.write(self._fd, data)
            if written != len(data):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            os.fsync(self._fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self._size)   # no half-written record
            raise StateLogError(f"state log {self.path}: {exc.strerror or exc} (after "
                                f"{self.records} records of this run)") from None
        self._size += written
        self.records += 1

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self._fd)

    @staticmethod
    def replay(path: Path) -> list[dict[str, Any]]:
        """Records of a log; a line cut by a crash (the last one) is skipped.

        A last line without its newline is where a crash cut a write: it is skipped
        silently, and opening the log (`StateLog`) says so once as it removes it. Any other
        unreadable line is reported here."""
        if not path.exists():
            return []
        out = []
        with open(path, encoding="utf-8") as fh:
            for n, line in enumerate(fh, 1):
                rec = _record(line)
                if rec is not None:
                    out.append(rec)
                elif line.strip() and line.endswith("\n"):
                    log.warning("%s:%d: unreadable record skipped", path, n)
        return out


def _record(line: str) -> Any | None:
    """The record a line of a log holds; None for a blank or unreadable (cut) one."""
    line = line.strip()
    if not line:
        return None
    try:
        return json.loads(line)
    except json.JSONDecodeError:
        return None


def obs_record(obs: Observation) -> dict[str, Any]:
    return {"r": "obs", "o": obs.observer, "s": obs.seq, "t": obs.time_ms, "k": obs.kind,
            "c": [[x, y, int(occ)] for (x, y), occ in obs.cells]}


def obs_from_record(rec: dict[str, Any]) -> Observation:
    return Observation(observer=int(rec["o"]), seq=int(rec["s"]), time_ms=int(rec["t"]),
                       cells=tuple(((int(x), int(y)), bool(o)) for x, y, o in rec["c"]),
                       kind=int(rec.get("k", 1)))
