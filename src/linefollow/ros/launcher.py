"""``linefollow ros launch learn|drive [NAME:=VALUE ...]``: roslaunch our launch files with no
set-up by hand.

roslaunch finds package ``linefollow`` through ``ROS_PACKAGE_PATH`` and starts its node script
``nodes/linefollow_ros``, which runs ``$LINEFOLLOW_PYTHON -m linefollow ros ...``. This command
sets both for this installation (the folder of this module, the Python running it) and runs
``roslaunch linefollow <what>.launch``. ``learn.launch`` sets ``/use_sim_time``; when roslaunch
ends (done, Ctrl-C, SIGTERM, SIGHUP), the parameter is put back as it was before (deleted if it
was not set), so a later node on the same master does not wait for a ``/clock`` nobody publishes.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from linefollow.common.errors import LinefollowError

PACKAGE_DIR = Path(__file__).resolve().parent
LAUNCH_FILES = ("learn", "drive")


def add_launch_parser(rsub) -> None:
    p = rsub.add_parser("launch", help="roslaunch learn.launch or drive.launch of this install",
                        description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=LAUNCH_FILES, help="learn: sim + learner; drive: a driver")
    p.add_argument("launch_args", nargs="*", metavar="NAME:=VALUE",
                   help="launch arguments, e.g. episodes:=2000 out:=$PWD/runs/ros (see the file)")
    p.set_defaults(run=run)


def launch_env(env: dict | None = None) -> dict:
    """The environment roslaunch needs to find and run this installation's package."""
    env = dict(os.environ if env is None else env)
    paths = [str(PACKAGE_DIR)] + [q for q in env.get("ROS_PACKAGE_PATH", "").split(os.pathsep)
                                  if q and Path(q).resolve() != PACKAGE_DIR]
    env["ROS_PACKAGE_PATH"] = os.pathsep.join(paths)
    env["LINEFOLLOW_PYTHON"] = sys.executable
    return env


class SimTimeParam:
    """Remembers /use_sim_time on the master and puts it back (or deletes it) afterwards."""

    def __init__(self, uri: str):
        import xmlrpc.client

        self.master = xmlrpc.client.ServerProxy(uri)
        self.had, self.value = False, None
        try:
            code, _, has = self.master.hasParam("/linefollow_launch", "/use_sim_time")
            if code == 1 and has:
                self.had = True
                self.value = self.master.getParam("/linefollow_launch", "/use_sim_time")[2]
        except OSError:   # no master yet: roslaunch starts one, and it ends with roslaunch
            self.master = None

    def restore(self) -> None:
        if self.master is None:
            return
        try:
            if self.had:
                self.master.setParam("/linefollow_launch", "/use_sim_time", self.value)
            else:
                self.master.deleteParam("/linefollow_launch", "/use_sim_time")
        except OSError:
            pass


def run(args) -> int:
    bad = [a for a in args.launch_args if ":=" not in a]
    if bad:
        raise LinefollowError(f"unexpected argument(s) {bad} (launch arguments look like "
                              "NAME:=VALUE)")
    roslaunch = shutil.which("roslaunch")
    if roslaunch is None:
        from linefollow.ros.rosutil import INSTALL_HINT

        raise LinefollowError(INSTALL_HINT + " (roslaunch not found)")
    env = launch_env()
    sim_time = SimTimeParam(env.get("ROS_MASTER_URI") or "http://localhost:11311")
    cmd = [roslaunch, "linefollow", f"{args.what}.launch", *args.launch_args]
    print("running: " + " ".join(cmd), file=sys.stderr)
    # Its own session: a Ctrl-C in the terminal reaches roslaunch once (forwarded), not twice.
    proc = subprocess.Popen(cmd, env=env, start_new_session=True)
    forward = {s: signal.signal(s, lambda signum, frame: proc.send_signal(signum))
               for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        rc = proc.wait()
    finally:
        for s, old in forward.items():
            signal.signal(s, old)
        sim_time.restore()
    return rc
