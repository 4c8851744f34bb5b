"""A dependency-free progress line on stderr: redrawn in place on a terminal, else a line at
every tenth of the work and at least every ``NOT_A_TTY_EVERY_S`` seconds.

A heartbeat thread keeps the line alive while the work between two updates is long (numba
compiling, one slow generation, a video encoder): on a terminal the elapsed time ticks every
``TTY_TICK_S``, elsewhere the last line is repeated with the time spent. So no command that
shows a Progress is silent for more than a few seconds on a terminal, or 30 s in a log.
"""

from __future__ import annotations

import sys
import threading
import time

NOT_A_TTY_EVERY_S = 30.0   # longest gap between two lines in a log (output not a terminal)
TTY_TICK_S = 1.0           # a terminal's line is redrawn at least this often
BAR_WIDTH = 24
LINE_WIDTH = 160           # a terminal line is cut here (a redraw in place must fit one row)
STATE_FRESH_S = 1.0        # ``due`` keeps the heartbeat's state at most this old


class Progress:
    """``update(done)`` of ``total`` (0: work of no known size, the line says what it does and
    the time spent); ``close()`` when the work ends (stops the heartbeat).

    ``text``: what the heartbeat's lines say before the first update.
    ``clock``: "wall" (time left from the wall time per unit so far) or "cpu" (from this
    process's CPU time per unit: steady when other jobs share the cores; the line says so).
    """

    def __init__(self, total: int, label: str, stream=None, min_interval: float = 0.1,
                 clock: str = "wall", heartbeat: bool = True,
                 log_every_s: float = NOT_A_TTY_EVERY_S, text: str = "starting"):
        self.unknown = total <= 0          # work of no known size: no bar, no time left
        self.total = max(total, 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.min_interval = min_interval
        self.clock = clock
        self.log_every_s = log_every_s
        self._last = 0.0
        self._last_decile = -1
        self._last_line = ""
        self.shown = -1                          # ``done`` of the last line written
        self._state = (0, text, None, None)      # the last update's (done, text, elapsed, ret)
        self._state_t = time.perf_counter()
        self._cpu_at_update = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.t0 = time.perf_counter()
        self.c0 = time.process_time()
        self._thread = None
        if heartbeat:
            self.start_heartbeat()

    def start_heartbeat(self) -> None:
        """Start the heartbeat thread (the constructor does, unless ``heartbeat=False``: a
        caller that forks worker processes starts it after them, so that no child is forked
        while the thread holds the stream's lock)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._beat, daemon=True,
                                            name=f"progress {self.label}")
            self._thread.start()

    def due(self, done: int) -> bool:
        """Whether ``update(done)`` now would write a line, or the heartbeat's state is older
        than ``STATE_FRESH_S``: a caller that updates thousands of times a second (Q-learning's
        episodes) builds its text only then."""
        now = time.perf_counter()
        return now - self._state_t >= STATE_FRESH_S or not self._quiet(done, now)

    def _quiet(self, done: int, now: float) -> bool:
        """Whether an update at ``done`` now, unforced, writes nothing: a terminal is redrawn at
        most every ``min_interval`` (and at the end), a log gets a line at each tenth and at
        least every ``log_every_s``, work of unknown size in a log only the heartbeat's line."""
        if self.tty:
            return now - self._last < self.min_interval and done < self.total
        if self.unknown:
            return now - self._last < self.log_every_s
        return 10 * done // self.total == self._last_decile and now - self._last < self.log_every_s

    def update(self, done: int, text: str = "", force: bool = False,
               elapsed: float | None = None, mean_return: float | None = None) -> None:
        """Redraw at ``done`` of ``total``. ``elapsed``: the learner's own wall time (so that
        the last line shows what its summary shows; default: since this bar was made);
        ``mean_return``: mean return of the last 100 episodes."""
        now = time.perf_counter()
        with self._lock:
            self._state, self._state_t = (done, text, elapsed, mean_return), now
            self._cpu_at_update = time.process_time() - self.c0
            if not force and self._quiet(done, now):
                return          # (a log of unknown work: ``say`` wrote the news)
            self._last_decile = 10 * done // self.total
            self._write(done, self._line(done, text, elapsed, mean_return, now), now)

    def _line(self, done: int, text: str, elapsed, mean_return, now: float) -> str:
        spent = now - self.t0 if elapsed is None else elapsed
        if self.unknown:            # no count to show: what it does and the time spent
            return f"{self.label} | {text} | {spent:.0f} s" if text else f"{self.label} | {spent:.0f} s"
        fill = int(BAR_WIDTH * min(done, self.total) / self.total)
        bar = "#" * fill + "-" * (BAR_WIDTH - fill)
        parts = [f"{self.label} [{bar}] {done}/{self.total}"]
        if mean_return is not None and mean_return == mean_return:     # not nan
            parts.append(f"return {mean_return:.1f}")
        if text:
            parts.append(text)
        return " | ".join(parts) + f" | {spent:.2f} s, {self._left(done, spent)}"

    def _left(self, done: int, spent: float) -> str:
        """Time left: the time per unit up to the last update times the units left, less what
        was spent since that update (so a heartbeat between two updates counts down)."""
        if done >= self.total:
            return "done"
        if done <= 0:
            return "? left"
        if self.clock == "cpu":
            cpu_now = time.process_time() - self.c0
            left = max(self._cpu_at_update * (self.total - done) / done
                       - (cpu_now - self._cpu_at_update), 0.0)
            # wall seconds per CPU second so far: what sharing the cores costs
            share = spent / cpu_now if cpu_now > 0 else float("nan")
            return f"{_duration(left)} of CPU left, ~{_duration(left * share)} at this load"
        at_update = spent - (time.perf_counter() - self._state_t)
        left = at_update * (self.total - done) / done - (spent - at_update)
        return f"{_duration(max(left, 0.0))} left"

    def _write(self, done: int, line: str, now: float) -> None:
        if line == self._last_line:      # the final redraw repeats the last 100 % line
            return
        self._last, self._last_line, self.shown = now, line, done
        if self.tty:
            self.stream.write("\r" + line[:LINE_WIDTH].ljust(120))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def _beat(self) -> None:
        """Between updates: tick the elapsed time (terminal) or repeat the line (a log)."""
        every = TTY_TICK_S if self.tty else self.log_every_s
        while not self._stop.wait(min(every, TTY_TICK_S)):
            now = time.perf_counter()
            with self._lock:
                if self._stop.is_set() or now - self._last < every:
                    continue
                done, text, elapsed, ret = self._state
                if elapsed is not None:               # the learner's clock, run on since
                    elapsed += now - self._state_t
                self._write(done, self._line(done, text, elapsed, ret, now), now)

    def say(self, message: str, stream=None) -> None:
        """Print ``message`` (to ``stream``, default stdout) as a line of its own: on a terminal
        the progress line is cleared first and drawn again below it."""
        out = stream or sys.stdout
        with self._lock:
            if self.tty and self._last_line:
                self.stream.write("\r" + " " * 120 + "\r")
                self.stream.flush()
            out.write(message + "\n")
            out.flush()
            self._last = time.perf_counter()     # a line was written: the heartbeat waits
            if self.tty and self._last_line:
                self.stream.write("\r" + self._last_line[:LINE_WIDTH].ljust(120))
                self.stream.flush()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.tty:
            with self._lock:
                self.stream.write("\n")
                self.stream.flush()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _duration(s: float) -> str:
    if s != s:          # nan: nothing done yet
        return "?"
    if s < 60:
        return f"{s:.1f} s"
    m, s = divmod(int(round(s)), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}" if m >= 60 else f"{m}:{s:02d}"
