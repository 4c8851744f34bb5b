"""A private ROS master and node processes for tests and benchmarks (no rospy in this process).

``with RosMaster() as m:`` starts ``roscore`` (or ``rosmaster --core``) on a free port with its
own ROS_HOME / ROS_LOG_DIR in a temporary folder, ``ROS_IP=127.0.0.1``; ``m.env`` is the
environment for nodes, ``m.spawn([...])`` starts one (``linefollow ros ...`` by default) in its
own process group, and leaving the block stops every process it started (SIGINT, then SIGKILL).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import xmlrpc.client
from pathlib import Path

_HINT = "(ROS 1 is Debian's: `make ros-deps` in the linefollow clone)"


def ros_available() -> str | None:
    """None when rospy and roscore are usable here, else why not."""
    if shutil.which("roscore") is None and shutil.which("rosmaster") is None:
        return "roscore is not installed " + _HINT
    try:
        import importlib.util

        if importlib.util.find_spec("rospy") is None:
            return "rospy is not importable " + _HINT
    except (ImportError, ValueError):
        return "rospy is not importable " + _HINT
    return None


def default_sigint() -> None:
    """preexec_fn for children we stop with SIGINT: a shell starts background jobs with SIGINT
    ignored, the children would inherit that, and Python then installs no Ctrl-C handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _started(pid: int) -> str | None:
    """When process ``pid`` started (field 22 of ``/proc/PID/stat``), None when it is gone:
    with its pid, what tells that process apart from a later one given the same pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _descendants(pid: int) -> list[tuple[int, str]]:
    """(pid, start) of every process below ``pid`` now (Linux: ``/proc/PID/task/*/children``)."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:   # the process may end at any moment of this walk
            tasks = os.listdir(f"/proc/{parent}/task")
        except OSError:
            continue
        for task in tasks:
            try:
                kids = [int(k) for k in Path(f"/proc/{parent}/task/{task}/children").read_text().split()]
            except (OSError, ValueError):
                continue
            found += [(k, t) for k in kids if (t := _started(k)) is not None]
            todo += kids
    return found


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    """``sig`` to the process group ``proc`` leads (it was started in a session of its own).
    Until reaped, a child keeps its pid; the group outlives its leader while members remain,
    and Linux gives no new process the pid of a live group. So once ``proc`` is reaped, a
    process of that pid is someone else's, and nothing is sent."""
    if proc.returncode is not None and _started(proc.pid) is not None:
        return
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


class RosMaster:
    def __init__(self, core: str = "roscore", timeout: float = 20.0):
        self.core = core
        self.timeout = timeout
        self.procs: list[subprocess.Popen] = []
        self.tmp = Path(tempfile.mkdtemp(prefix="linefollow-ros-"))
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.env = dict(os.environ, ROS_MASTER_URI=self.uri, ROS_IP="127.0.0.1",
                        ROS_HOME=str(self.tmp), ROS_LOG_DIR=str(self.tmp / "log"),
                        PYTHONUNBUFFERED="1")
        self.env.pop("ROS_HOSTNAME", None)
        self.master = None

    def __enter__(self) -> "RosMaster":
        self._start_master()
        return self

    def restart_master(self) -> None:
        """Stop the master and start a new one on the same port (the nodes keep running)."""
        self.stop(self.master)
        self.procs.remove(self.master)
        self._start_master()

    def _start_master(self) -> None:
        cmd = ["roscore", "-p", str(self.port)] if self.core == "roscore" and shutil.which("roscore") \
            else ["rosmaster", "--core", "-p", str(self.port)]
        self.master = self._popen(cmd, self.tmp / "master.log")
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self.master.poll() is not None:
                raise RuntimeError(f"{cmd[0]} exited: {(self.tmp / 'master.log').read_text()[-2000:]}")
            try:
                code, _, (_, subs, _) = xmlrpc.client.ServerProxy(self.uri).getSystemState("/probe")
                # roscore starts rosout after the master answers, in a session of its own: a
                # stop before then missed it, and a test skipped at once left rosout running
                if code == 1 and (cmd[0] != "roscore" or any(t == "/rosout" for t, _ in subs)):
                    return
            except OSError:
                pass
            time.sleep(0.05)
        self.close()
        raise RuntimeError(f"no ROS master at {self.uri} after {self.timeout} s")

    def _popen(self, cmd, log: Path, **kw) -> subprocess.Popen:
        fh = open(log, "wb")
        p = subprocess.Popen(cmd, env=kw.pop("env", self.env), stdout=fh, stderr=subprocess.STDOUT,
                             start_new_session=True, preexec_fn=default_sigint, **kw)
        p._log_path = log  # type: ignore[attr-defined]
        fh.close()
        self.procs.append(p)
        return p

    def spawn(self, args: list[str], name: str, python_module: str = "linefollow",
              env: dict | None = None) -> subprocess.Popen:
        """``python -m linefollow ARGS`` (or another module) as a node; output in ``log(name)``."""
        cmd = [sys.executable, "-m", python_module, *args]
        return self._popen(cmd, self.log(name), env=env or self.env)

    def log(self, name: str) -> Path:
        return self.tmp / f"{name}.log"

    def output(self, proc) -> str:
        try:
            return Path(proc._log_path).read_text(errors="replace")
        except OSError:
            return ""

    def _processes(self) -> list[tuple[int, bytes]]:
        """(pid, command line) of every process with this master's private ROS_HOME: ours
        alone, whichever session roslaunch put it in."""
        mine = f"ROS_HOME={self.tmp}".encode()
        found = []
        for entry in Path("/proc").iterdir():
            try:
                if entry.name.isdigit() and mine in (entry / "environ").read_bytes().split(b"\0"):
                    found.append((int(entry.name), (entry / "cmdline").read_bytes()))
            except OSError:
                continue
        return found

    def dump_stacks(self, wait: float = 1.0) -> list[int]:
        """SIGUSR1 to every linefollow process on this master (roslaunch's nodes too): each
        prints its threads' stacks to its log (``cli.app.main``). Their pids."""
        found = []
        for pid, cmdline in self._processes():
            if b"\0-m\0linefollow\0" in cmdline:   # python -m linefollow, not ROS's own
                try:
                    os.kill(pid, signal.SIGUSR1)
                    found.append(pid)
                except OSError:
                    pass
        if found:
            time.sleep(wait)
        return found

    def report(self, chars: int = 1200) -> str:
        """The end of every log here (the master's, each node's, roslaunch's) after the stacks
        of the nodes still running: what a failed test prints, since the node that hung is
        often not the one that was waited for."""
        self.dump_stacks()
        parts = []
        for log in sorted(self.tmp.rglob("*.log")):
            text = log.read_text(errors="replace")[-chars:]
            parts.append(f"--- {log.relative_to(self.tmp)} ---\n{text}")
        return "\n".join(parts)

    @staticmethod
    def stop(proc: subprocess.Popen, timeout: float = 10.0) -> int | None:
        """SIGINT to ``proc``'s process group, then after ``timeout`` s SIGKILL to the group and
        to every process it had started: roslaunch (``roscore``) starts rosmaster and rosout in
        sessions of their own, and a roscore killed before it stopped them left both running.
        The pid of a process reaped before may be another process's now: that one is spared."""
        children = _descendants(proc.pid) if proc.poll() is None else []
        if proc.poll() is None:
            _signal_group(proc, signal.SIGINT)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        _signal_group(proc, signal.SIGKILL)   # whatever is left of its process group
        for pid, start in children:   # and of the processes it started, if still the same
            if _started(pid) == start:
                try:
                    os.kill(pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
        try:
            return proc.wait(5)
        except subprocess.TimeoutExpired:
            return None

    def close(self) -> None:
        for p in reversed(self.procs):
            self.stop(p)
        self.procs.clear()
        for pid, _ in self._processes():   # what roslaunch left in sessions of their own
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass

    def __exit__(self, *exc) -> None:
        self.close()

    def cleanup(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)
