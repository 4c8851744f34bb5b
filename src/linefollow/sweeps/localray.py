"""A throw-away Ray cluster of N nodes on this machine, for tests and measurements.

Each node is one ``ray start --block`` process (in its own process group, with its own temp
dir, on free ports, 1 CPU by default); stopping the cluster signals those process groups by id.
Never ``ray stop``: it stops every Ray cluster on the machine, other users' too.

    python -m linefollow.sweeps.localray --nodes 2 -- linefollow sweep ... --address {address}
"""

from __future__ import annotations

import argparse
import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], log: Path, env: dict) -> subprocess.Popen:
    ray = Path(sys.executable).parent / "ray"
    return subprocess.Popen([str(ray), "start", "--block", "--disable-usage-stats", *args],
                            stdout=log.open("w"), stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)


def _wait_started(proc: subprocess.Popen, log: Path, timeout: float = 180.0) -> None:
    t0 = time.monotonic()
    while "Ray runtime started" not in log.read_text():
        if proc.poll() is not None:
            raise RuntimeError(f"ray start failed: {log.read_text()[-2000:]}")
        if time.monotonic() - t0 > timeout:
            raise RuntimeError(f"ray start did not come up in {timeout:.0f} s ({log})")
        time.sleep(0.2)


def stop(proc: subprocess.Popen) -> None:
    """SIGTERM to the node's process group (``ray start --block`` ends its processes), then
    SIGKILL to whatever is left in that group."""
    with contextlib.suppress(ProcessLookupError):
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


@contextlib.contextmanager
def local_cluster(nodes: int = 2, cpus: int = 1):
    """Yields {"address", "env"}: pass ``env`` to every process that talks to the cluster (it
    holds the cluster's auth token path, in the cluster's temp dir)."""
    root = Path(tempfile.mkdtemp(prefix="lfrc-"))   # short: Ray's socket paths have a limit
    token = root / "token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    env = {**os.environ, "RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0",
           "RAY_worker_niceness": "0",   # workers at this process's priority, not 15 nicer
           "RAY_TMPDIR": str(root)}      # Ray's lock files here, not in /tmp/_ray_lockfiles
    port = free_port()
    procs: list[subprocess.Popen] = []
    try:
        for i in range(nodes):
            where = ["--head", "--port", str(port), "--include-dashboard=false"] if i == 0 else \
                ["--address", f"127.0.0.1:{port}"]
            log = root / f"node{i}.log"
            procs.append(_start([*where, "--num-cpus", str(cpus), "--temp-dir", str(root / f"n{i}"),
                                 "--dashboard-agent-listen-port", str(free_port())], log, env))
            _wait_started(procs[-1], log)
        yield {"address": f"127.0.0.1:{port}", "env": env}
    finally:
        for proc in reversed(procs):
            stop(proc)
        shutil.rmtree(root, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m linefollow.sweeps.localray", description=__doc__.split("\n")[0])
    p.add_argument("--nodes", type=int, default=2)
    p.add_argument("--cpus", type=int, default=1, help="CPUs of each node")
    p.add_argument("command", nargs=argparse.REMAINDER, help="-- CMD ... ({address} is replaced)")
    args = p.parse_args(argv)
    cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not cmd or args.nodes < 1:
        p.error("give --nodes >= 1 and a command after --")
    with local_cluster(args.nodes, args.cpus) as cluster:
        cmd = [c.replace("{address}", cluster["address"]) for c in cmd]
        return subprocess.run(cmd, env=cluster["env"]).returncode


if __name__ == "__main__":
    sys.exit(main())
