"""The ``linefollow`` command line: the parser built from the command modules, and ``main``.

Each sub-command is a module with ``add_parser(sub, name, help_text)`` and ``run(args) -> int``
(``commands/`` for those that are only a command, the others beside their library code);
``COMMANDS`` lists them. Their options come from ``options.py``. A command module imports nothing
heavy at import time (torch, rospy, matplotlib), so building the parser stays light and
``linefollow train`` never imports torch or rospy.
"""

from __future__ import annotations

import os
import signal
import sys

from linefollow import __version__
from linefollow.cli.commands import drive, limit, perceive, plot, tracks, train
from linefollow.common.errors import LinefollowError
from linefollow.options import Parser
from linefollow.ros import cli as ros_cli
from linefollow.ros import replay
from linefollow.sweeps import sweep
from linefollow.tools import bench, calibrate, compare

# (name, module, one-line help), in the order of ``linefollow --help``.
COMMANDS = (
    ("train", train, "learn to follow the line (Q-learning by default)"),
    ("drive", drive, "drive the track with a learned or hand-written policy"),
    ("perceive", perceive, "print the line state of camera images (PNG/JPEG)"),
    ("plot", plot, "write PNG plots of a run folder"),
    ("tracks", tracks, "list the built-in tracks, or draw one as PNG"),
    ("ros", ros_cli, "run the agent or the simulator as ROS 1 nodes"),
    ("replay", replay, "feed a bag's camera frames through perception and a policy"),
    ("calibrate", calibrate, "fit the simulator's physical parameters to the Gazebo lap times"),
    ("compare", compare, "every driver on the same tracks, in one table"),
    ("bench", bench, "benchmarks: steps per second, reset time, training wall time, memory"),
    ("limit", limit, "the track's minimum lap time: a point mass on the centreline"),
    ("sweep", sweep, "train and evaluate over grids of options, seeds and tracks on Ray Tune"),
)


def build_parser() -> Parser:
    parser = Parser(prog="linefollow", description="A 3pi robot learns to follow a line.")
    parser.add_argument("--version", action="version", version=f"linefollow {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=Parser)
    for name, module, help_text in COMMANDS:
        module.add_parser(sub, name, help_text)
    return parser


# Signals that end a run like Ctrl-C (what `timeout`, `kill`, `docker stop`, Slurm and a dropped
# SSH session send): the learners catch the KeyboardInterrupt and save what they learned.
_STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _stop_like_ctrl_c(received: list) -> None:
    def handler(signum, frame):
        received.append(signum)
        if len(received) == 1:   # a second one must not interrupt the saving of the first
            raise KeyboardInterrupt
        if signum == signal.SIGINT:   # a third Ctrl-C is the way out of a save that hangs
            if received.count(signal.SIGINT) > 2:
                raise KeyboardInterrupt
            print("linefollow: saving what was learned (Ctrl-C once more quits without saving)",
                  file=sys.stderr, flush=True)

    for sig in _STOP_SIGNALS:
        if signal.getsignal(sig) is signal.SIG_DFL:   # an ignored signal (nohup) stays ignored
            signal.signal(sig, handler)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, handler)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # a bad option (one line printed) or --help: its exit code
        return int(exc.code or 0)
    received: list = []
    if args.command != "ros":   # the ROS nodes handle their signals themselves (ros/rosutil.py)
        _stop_like_ctrl_c(received)
    try:
        rc = int(args.run(args) or 0)
    except LinefollowError as exc:
        print(f"linefollow {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"linefollow {args.command}: interrupted", file=sys.stderr)
        rc = 130
    except BrokenPipeError:  # the reader went away (e.g. `| head`): what was saved stays saved
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        print(f"linefollow {args.command}: error: {exc}", file=sys.stderr)
        return 2
    # 128 + the signal's number, as a shell reports a process that a signal ended.
    return 128 + received[0] if received and rc == 130 else rc


if __name__ == "__main__":
    sys.exit(main())
