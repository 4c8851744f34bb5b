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
        self._last_line = ""
        self.t0 = time.perf_counter()

    def update(self, done: int, text: str = "", force: bool = False,
               elapsed: float | None = None, mean_return: float | None = None) -> None:
        """Redraw at ``done`` of ``total``. ``elapsed``: the learner's own wall time (so that
        the last line shows what its summary shows; default: since this bar was made);
        ``mean_return``: mean return of the last 100 episodes."""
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
        spent = now - self.t0 if elapsed is None else elapsed
        parts = [f"{self.label} [{bar}] {done}/{self.total}"]
        if mean_return is not None and mean_return == mean_return:     # not nan
            parts.append(f"return {mean_return:.1f}")
        if text:
            parts.append(text)
        left = spent * (self.total - done) / done if done > 0 else float("nan")
        line = " | ".join(parts) + f" | {spent:.2f} s, {_duration(left)} left"
        if line == self._last_line:      # the final redraw repeats the last 100 % line
            return
        self._last_line = line
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(120))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _duration(s: float) -> str:
    if s != s:          # nan: nothing done yet
        return "?"
    if s < 60:
        return f"{s:.1f} s"
    m, s = divmod(int(round(s)), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}" if m >= 60 else f"{m}:{s:02d}"
