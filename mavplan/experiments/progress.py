"""The campaign's progress line on stderr: tasks done, rate, time left."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """A redrawn bar on a terminal; elsewhere (a log file) a line every `every_s` seconds."""

    def __init__(self, total: int, stream: TextIO | None = None, every_s: float = 10.0) -> None:
        self.total = total
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every_s = every_s
        self.t0 = time.monotonic()
        self.last = 0.0
        self.done = 0

    def line(self) -> str:
        dt = max(time.monotonic() - self.t0, 1e-9)
        rate = self.done / dt
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        width = 24
        fill = int(width * self.done / self.total) if self.total else width
        eta = _clock(left) if left == left else "?"
        return (f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} tasks, "
                f"{rate:.2f} tasks/s, {eta} left")

    def update(self, done: int) -> None:
        self.done = done
        now = time.monotonic()
        if self.tty and (now - self.last > 0.2 or done == self.total):
            self.last = now
            print("\r" + self.line(), end="", file=self.stream, flush=True)
        elif not self.tty and (now - self.last > self.every_s or done == self.total):
            self.last = now
            print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=self.stream, flush=True)
