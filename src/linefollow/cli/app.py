"""The ``linefollow`` command line: the parser built from the command modules, and ``main``.

Each sub-command is a module with ``add_parser(sub, name, help_text)`` and ``run(args) -> int``
(``commands/`` for those that are only a command, the others beside their library code);
``COMMANDS`` lists them, each with a function that imports it. Their options come from
``options.py``. ``main`` imports only the module of the command it runs (``linefollow --help``
none: it lists their one-line helps), and a command module imports nothing heavy at import time
(torch, rospy, matplotlib), so ``linefollow train`` never imports torch or rospy.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys

from linefollow import __version__
from linefollow.common import signals
from linefollow.common.errors import LinefollowError
from linefollow.options import Parser


# Each command's module, imported when that command runs: all of them together took 0.2 s
# (numpy among them), which ``linefollow --help`` paid for a list of names.
def _train():
    from linefollow.cli.commands import train
    return train


def _drive():
    from linefollow.cli.commands import drive
    return drive


def _perceive():
    from linefollow.cli.commands import perceive
    return perceive


def _plot():
    from linefollow.cli.commands import plot
    return plot


def _tracks():
    from linefollow.cli.commands import tracks
    return tracks


def _ros():
    from linefollow.ros import cli as ros_cli
    return ros_cli


def _replay():
    from linefollow.ros import replay
    return replay


def _calibrate():
    from linefollow.cli.commands import calibrate
    return calibrate


def _compare():
    from linefollow.tools import compare
    return compare


def _bench():
    from linefollow.tools import bench
    return bench


def _limit():
    from linefollow.cli.commands import limit
    return limit


def _sweep():
    from linefollow.sweeps import sweep
    return sweep


# (name, the function that imports its module, one-line help), in the order of ``--help``.
COMMANDS = (
    ("train", _train, "learn to follow the line (Q-learning by default)"),
    ("drive", _drive, "drive the track with a learned or hand-written policy"),
    ("perceive", _perceive, "print the line state of camera images (PNG/JPEG)"),
    ("plot", _plot, "write PNG plots of a run folder"),
    ("tracks", _tracks, "list the built-in tracks, or draw one as PNG"),
    ("ros", _ros, "run the agent or the simulator as ROS 1 nodes"),
    ("replay", _replay, "feed a bag's camera frames through perception and a policy"),
    ("calibrate", _calibrate, "fit the simulator's physical parameters to the Gazebo lap times"),
    ("compare", _compare, "every driver on the same tracks, in one table"),
    ("bench", _bench, "benchmarks: steps per second, reset time, training wall time, memory"),
    ("limit", _limit, "the track's minimum lap time: a point mass on the centreline"),
    ("sweep", _sweep, "train and evaluate over grids of options, seeds and tracks on Ray Tune"),
)


def build_parser(argv: list[str] | None = None) -> Parser:
    """The parser of every command, or, given ``argv``, of the command it names only (the
    others listed by name and help: enough for ``--help`` and for an unknown command's error)."""
    parser = Parser(prog="linefollow", description="A 3pi robot learns to follow a line.")
    parser.add_argument("--version", action="version", version=f"linefollow {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=Parser)
    # The top level has options only (--help, --version): the first other word is the command.
    named = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for name, load, help_text in COMMANDS:
        if named is None or name == named:
            load().add_parser(sub, name, help_text)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # a bad option (one line printed) or --help: its exit code
        return int(exc.code or 0)
    if signal.getsignal(signal.SIGUSR1) is signal.SIG_DFL and sys.stderr is sys.__stderr__ \
            and sys.stderr is not None:
        # `kill -USR1 PID` prints every thread's stack: what a hung node (or run) is waiting for
        # (a process's own stderr only: a caller's captured one has no file descriptor)
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    from linefollow.common.cache import keep_torch_cache_here

    keep_torch_cache_here()
    if args.command != "ros":   # the ROS nodes handle their signals themselves (ros/rosutil.py)
        signals.stop_like_ctrl_c()   # the learners catch the KeyboardInterrupt and save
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
    return signals.exit_code(True) if rc == 130 else rc


if __name__ == "__main__":
    sys.exit(main())
