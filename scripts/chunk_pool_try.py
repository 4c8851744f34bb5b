"""A tried and rejected dispatch: the vector env's robots in chunks handed out to Python threads.

    .venv/bin/python scripts/chunk_pool_try.py [--busy] [--rounds 9] [--chunks 8] [--slice 0.3]

numba's parallel loop joins its threads at the end of every step, so a step waits for a
thread whose core another process holds. Here the main thread and THREADS - 1 helper threads
claim chunks of robots from a shared counter and run the serial kernel on them (it releases
the GIL); the main thread claims the chunks a helper has not woken up for, and waits only for
chunks already claimed. The script first checks that the pool and the parts (below) give the
default's bytes over 300 steps, then times the default dispatch (``Simulator._dispatch``), the pool, the serial loop,
numba's threads at every step, numba's threads over ``--chunks`` parts handed out one at a
time (``numba.parallel_chunksize(1)``) and CartPoleVectorEnv, N = 4096, in alternating slices
of wall time (``bench._timed_once``); ``--busy`` runs a spinning process beside them
(``neighbour.busy_neighbour``, as ``make bench``). ``--sched-slice-us US`` asks the kernel
for scheduler slices of US microseconds for every thread of the process (Linux 6.12 and later
let a fair-class thread with a shorter slice preempt a running one when it wakes), and
numba's threading layer and libgomp's waiting are chosen by their environment variables
(``NUMBA_THREADING_LAYER``, ``OMP_WAIT_POLICY``). docs/benchmarks.md has its figures.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import statistics
import struct
import threading

import gymnasium as gym
import numba
import numpy as np

from linefollow.engines.core import _kernels
from linefollow.env.gym_env import LineFollowVectorEnv
from linefollow.tools import bench, neighbour

N = 4096
MODES = ("default", "pool", "serial", "threads", "parts")


class ChunkPool:
    """Chunks of one kernel call shared by the calling thread and ``helpers`` threads."""

    def __init__(self, helpers: int):
        self.cv = threading.Condition()
        self.gen = 0            # the job's number: a helper wakes for each new one
        self.job = None         # (kernel, chunk bounds, head, scratch rows, tail, results)
        self.next = 0           # the next chunk to claim
        self.inflight = 0       # chunks claimed and not finished
        for t in range(1, helpers + 1):
            threading.Thread(target=self._helper, args=(t,), daemon=True).start()

    def _claim(self):
        with self.cv:
            if self.job is None or self.next >= len(self.job[1]):
                return None
            self.next += 1
            self.inflight += 1
            return self.job, self.next - 1

    def _finished(self) -> None:
        with self.cv:
            self.inflight -= 1
            if self.inflight == 0 and self.next >= len(self.job[1]):
                self.cv.notify_all()

    def _work(self, t: int) -> None:
        while (claim := self._claim()) is not None:
            (fn, bounds, head, scratch, tail, res), k = claim
            res[k] = fn(*bounds[k], *head, *scratch[t], *tail)   # scratch rows t: thread t's own
            self._finished()

    def _helper(self, t: int) -> None:
        seen = 0
        while True:
            with self.cv:
                while self.gen == seen:
                    self.cv.wait()
                seen = self.gen
            self._work(t)

    def run(self, fn, n: int, chunks: int, head: tuple, scratch, tail: tuple) -> list:
        bounds = [(n * k // chunks, n * (k + 1) // chunks) for k in range(chunks)]
        res = [None] * chunks
        with self.cv:
            self.job = (fn, bounds, head, scratch, tail, res)
            self.next = 0
            self.gen += 1
            self.cv.notify_all()
        self._work(0)
        with self.cv:
            while self.inflight > 0 or self.next < len(bounds):
                self.cv.wait()
            self.job = None
        return res


def pooled_dispatch(pool: ChunkPool, chunks: int):
    """A ``Simulator._dispatch`` through ``pool`` (actions checked before any chunk steps)."""
    def dispatch(sim, name: str, head: tuple, tail: tuple):
        if name == "step_auto" and (head[0].view(np.uint64) >= len(head[2])).any():
            return False
        fn = sim._bound(name, (0, sim.n, *head, sim._scratch[0], sim._lanes[0], *tail))
        res = pool.run(fn, sim.n, chunks, head, list(zip(sim._scratch, sim._lanes)), tail)
        return all(res) if name == "step_auto" else None
    return dispatch


def make(mode: str, dispatch, chunks: int = 8) -> LineFollowVectorEnv:
    """The vector env with the default dispatch, the pool, the loop alone, numba's threads at
    every step, or numba's threads over ``chunks`` parts handed out one at a time."""
    env = LineFollowVectorEnv(N)
    sim = env.sim
    if mode == "pool":
        sim._dispatch = dispatch.__get__(sim)
    elif mode == "serial":
        sim._threads_ok = False
    elif mode in ("threads", "parts"):
        sim._use_threads = lambda: True
    if mode == "parts":
        sim._scratch = np.zeros((chunks, sim._scratch.shape[1]), np.int32)
        sim._lanes = np.zeros((chunks, sim._lanes.shape[1]))
        call = sim._call

        def one_at_a_time(name, args):
            with numba.parallel_chunksize(1):
                return call(name, args)
        sim._call = one_at_a_time
    return env


def same_steps(dispatch, chunks: int, steps: int = 300) -> None:
    """Exit unless the pool and the parts give the default's steps."""
    envs = {m: make(m, dispatch, chunks) for m in ("default", "pool", "parts")}
    for env in envs.values():
        env.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(steps):
        act = rng.integers(0, envs["default"].single_action_space.n, N)
        want, *got = (env.step(act) for env in envs.values())
        for r in got:
            if not all(np.array_equal(x, y) for x, y in zip(want[:4], r[:4])):
                raise SystemExit("a dispatch's steps differ from the default's")
    print(f"the pool and the parts give the default's observations, rewards and flags over "
          f"{steps} steps")


def short_slices(us: int) -> None:
    """Every thread of this process on scheduler slices of ``us`` microseconds (sched_setattr:
    the fair class, nice 0, runtime = the slice; x86-64's system call numbers)."""
    libc = ctypes.CDLL(None, use_errno=True)
    attr = struct.pack("IIQiIQQQII", 56, 0, 0, 0, 0, us * 1000, 0, 0, 0, 0)
    for tid in os.listdir("/proc/self/task"):
        if libc.syscall(314, int(tid), ctypes.create_string_buffer(attr, 56), 0) != 0:
            raise SystemExit(f"sched_setattr: {os.strerror(ctypes.get_errno())}")
    print(f"every thread on {us} us scheduler slices")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--busy", action="store_true", help="a busy process beside the rounds")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--chunks", type=int, default=8)
    ap.add_argument("--slice", type=float, default=0.3, help="seconds per env and round")
    ap.add_argument("--sched-slice-us", type=int, default=0,
                    help="scheduler slices of this many microseconds for every thread")
    a = ap.parse_args()
    dispatch = pooled_dispatch(ChunkPool(_kernels.THREADS - 1), a.chunks)
    same_steps(dispatch, a.chunks)   # numba's threads and the pool's are running after it
    if a.sched_slice_us:
        short_slices(a.sched_slice_us)
    works = {m: bench._stepping(make(m, dispatch, a.chunks), N) for m in MODES}
    works["cartpole"] = bench._stepping(
        gym.make_vec("CartPole-v1", num_envs=N, vectorization_mode="vector_entry_point"), N)
    names = list(works)
    rates: dict = {k: [] for k in names}
    with neighbour.busy_neighbour() if a.busy else contextlib.nullcontext():
        for r in range(a.rounds):
            k0 = r % len(names)
            for k in names[k0:] + names[:k0]:
                rates[k].append(bench._timed_once(works[k], a.slice))
    for k in names[:-1]:
        ratio = statistics.median(c / x for c, x in zip(rates["cartpole"], rates[k]))
        print(f"{k}: {statistics.median(rates[k]) / 1e6:.2f} M steps/s, 1/{ratio:.2f} of CartPole")
    print(f"cartpole: {statistics.median(rates['cartpole']) / 1e6:.2f} M steps/s")


if __name__ == "__main__":
    main()
