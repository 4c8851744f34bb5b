"""Signals that end a run like Ctrl-C, for the CLI's commands and the ROS nodes alike.

SIGINT (Ctrl-C), SIGTERM (``kill``, ``timeout``, ``docker stop``, Slurm, roslaunch's second
request) and SIGHUP (a dropped terminal or SSH session): the first raises KeyboardInterrupt, so
that a learner saves what it learned and a node stops its robot and closes its files. A later
one must not cut that saving short: it is only recorded, and a third Ctrl-C is the way out of a
save that hangs.
"""

from __future__ import annotations

import signal
import sys

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
RECEIVED: list[int] = []   # the stop signals since ``stop_like_ctrl_c``, in order
_QUIT_AFTER = 3            # the Ctrl-C that quits while a save goes on


def _default(sig: int):
    return signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL


def stop_like_ctrl_c(keep_handled: bool = True) -> None:
    """Handle the stop signals from now on. ``keep_handled``: leave alone a signal that is not
    at its default (nohup's ignored SIGHUP stays ignored)."""
    RECEIVED.clear()
    for sig in STOP_SIGNALS:
        if not keep_handled or signal.getsignal(sig) is _default(sig):
            signal.signal(sig, _interrupt)


def _interrupt(signum, frame):
    RECEIVED.append(signum)
    if len(RECEIVED) == 1:
        raise KeyboardInterrupt
    if signum == signal.SIGINT:
        if RECEIVED.count(signal.SIGINT) >= _QUIT_AFTER:
            raise KeyboardInterrupt
        print("linefollow: still saving what was interrupted (Ctrl-C once more quits without "
              "it)", file=sys.stderr, flush=True)


def stop_requested() -> bool:
    """Whether a stop signal came since ``stop_like_ctrl_c``. Its KeyboardInterrupt can be
    lost (CPython ignores an exception raised in a finalizer, and some libraries catch
    everything), so a loop that a signal must end checks this too."""
    return bool(RECEIVED)


def raise_if_stopped() -> None:
    """KeyboardInterrupt if a stop signal came: for a loop to stop where its own was lost."""
    if RECEIVED:
        raise KeyboardInterrupt


def exit_code(interrupted: bool) -> int:
    """128 + the signal that interrupted (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP), as a shell
    reports a process that a signal ended; 0 when nothing did."""
    if not interrupted:
        return 0
    return 128 + (RECEIVED[0] if RECEIVED else signal.SIGINT)
