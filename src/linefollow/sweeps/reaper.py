"""The embedded Ray cluster dies with its sweep: its processes are reaped by process id.

Ray starts an embedded cluster's processes (GCS, raylet, agents, workers) as descendants of
the sweep's driver. When the driver is killed outright (SIGKILL, the OOM killer), some of them
(the dashboard and runtime-env agents) outlive it, and so does its temp folder. So a sweep
starts a watcher beside it (``watch``), in a session of its own, that notes the driver's new
descendants (those that appear after it started) with their start times in
``DIR/.ray-cluster.json`` while the driver runs; when the driver's end of a pipe closes
(however the driver ended) it kills the noted processes that still run (the same pid *and* start time: never a process that merely reused a number) and
removes the temp folder. ``reap`` does the same from the file, for ``--resume`` and the next
sweep into DIR, should the watcher have died too. Processes are never found by name, and
``ray stop`` (which stops every Ray on the machine) is never used.

The watcher runs ``python -m linefollow.sweeps.reaper DIR DRIVER_PID TMP`` and imports only the
standard library. Linux only (``/proc``); elsewhere it notes nothing.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

STATE = ".ray-cluster.json"   # in the sweep folder: the driver, its temp folder, its processes
TEMP_PREFIX = "lfray-"        # the only kind of folder ``reap`` removes (tune._init's)
LOOK_EVERY_S = 0.25           # how often the watcher lists the driver's descendants
STOP_WAIT_S = 10.0            # how long ``watch`` waits for the watcher at the end


def start_time(pid: int) -> str | None:
    """The process's start time (clock ticks since boot, /proc/PID/stat), None when none runs."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rfind(")") + 2:].split()   # after "pid (comm) ": state is field 3
    return fields[19] if len(fields) > 19 and fields[0] not in ("Z", "X") else None


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (children of each of its threads, recursively)."""
    out, todo = [], [pid]
    while todo:
        for task in Path(f"/proc/{todo.pop()}/task").glob("*"):
            with contextlib.suppress(OSError, ValueError):
                kids = [int(c) for c in (task / "children").read_text().split()]
                out.extend(kids)
                todo.extend(kids)
    return out


def _kill(procs: list) -> int:
    """SIGKILL each [pid, start time] that still runs as that same process: how many."""
    killed = 0
    for pid, started in procs:
        if start_time(pid) == started:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
                killed += 1
    return killed


def _remove_temp(tmp: str) -> None:
    path = Path(tmp)
    if path.name.startswith(TEMP_PREFIX) and path.is_absolute():   # never any other folder
        for _ in range(20):   # processes killed a moment ago may still be writing there
            shutil.rmtree(path, ignore_errors=True)
            if not path.exists():
                return
            time.sleep(0.1)


def _read(folder: Path) -> dict | None:
    try:
        state = json.loads((folder / STATE).read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(state, dict) and isinstance(state.get("driver"), list) \
        and isinstance(state.get("tmp"), str) and isinstance(state.get("procs"), list)
    return state if ok else None


class SweepRunning(RuntimeError):
    """Another sweep's driver still runs in this folder."""


def reap(folder: Path) -> int:
    """What a killed sweep left in ``folder``: its cluster's processes (killed) and temp
    folder (removed); how many processes. Raises ``SweepRunning`` when its driver still runs."""
    state = _read(folder)
    if state is None:
        return 0
    pid, started = state["driver"]
    if start_time(pid) == started:
        raise SweepRunning(f"a sweep is running in {folder} (process {pid})")
    procs = [p for p in state["procs"] if isinstance(p, list) and len(p) == 2]
    killed = _kill(procs)
    _remove_temp(state["tmp"])
    with contextlib.suppress(OSError):
        (folder / STATE).unlink()
    return killed


def _write(folder: Path, state: dict) -> None:
    tmp = folder / f"{STATE}.{os.getpid()}"
    try:
        tmp.write_text(json.dumps(state))
        os.replace(tmp, folder / STATE)
    except OSError:   # a full disk: the watcher still holds the list and kills from it
        with contextlib.suppress(OSError):
            tmp.unlink()


def _watch_loop(folder: Path, driver: int, tmp: str) -> None:
    """Note the driver's descendants until stdin closes; then kill those left, remove tmp."""
    state = {"driver": [driver, start_time(driver)], "tmp": tmp, "procs": []}
    known: dict[int, str] = {}
    before = set(descendants(driver))   # the driver's other children (and this watcher) stay
    _write(folder, state)
    print("watching", flush=True)       # the driver starts Ray only now
    while True:
        fresh = {p: s for p in descendants(driver) if p not in before
                 and p not in known and (s := start_time(p)) is not None}
        if fresh:
            known.update(fresh)
            state["procs"] = [[p, s] for p, s in known.items()]
            _write(folder, state)
        ready, _, _ = select.select([sys.stdin], [], [], LOOK_EVERY_S)
        if ready and not os.read(sys.stdin.fileno(), 64):   # EOF: the driver ended
            break
    _kill(state["procs"])
    _remove_temp(tmp)
    with contextlib.suppress(OSError):
        (folder / STATE).unlink()


@contextlib.contextmanager
def watch(folder: Path | None, tmp: str):
    """A watcher for this process's embedded cluster while the block runs (see the module's
    doc); at the end the pipe closes and the watcher kills what is left and exits."""
    if folder is None or not Path("/proc/self/task").is_dir():
        yield
        return
    proc = subprocess.Popen([sys.executable, "-m", "linefollow.sweeps.reaper", str(folder),
                             str(os.getpid()), tmp], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, start_new_session=True)
    proc.stdout.readline()   # it watches (or it failed: b""): Ray's processes come after this
    try:
        yield
    finally:
        proc.stdin.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=STOP_WAIT_S)


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # a Ctrl-C is for the sweep, not for us
    folder, driver, tmp = Path(argv[0]), int(argv[1]), argv[2]
    _watch_loop(folder, driver, tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
