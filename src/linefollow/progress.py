"""A dependency-free progress line on stderr: redrawn in place on a terminal, else every 10 %."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, label: str, stream=None, min_interval: float = 0.1):
        self.total = max(total, 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.min_interval = min_interval
        self._last = 0.0
        self._last_decile = -1
        self.t0 = time.perf_counter()

    def update(self, done: int, text: str = "", force: bool = False) -> None:
        now = time.perf_counter()
        decile = 10 * done // self.total
        if self.tty:
            if not force and now - self._last < self.min_interval and done < self.total:
                return
        elif not force and decile == self._last_decile:
            return
        self._last, self._last_decile = now, decile
        width = 24
        fill = int(width * done / self.total)
        bar = "#" * fill + "-" * (width - fill)
        line = f"{self.label} [{bar}] {done}/{self.total} {text} {now - self.t0:.1f}s"
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(120))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
