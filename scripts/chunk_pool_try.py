"""A tried and rejected dispatch: the vector env's robots in chunks handed out to Python threads.

    .venv/bin/python scripts/chunk_pool_try.py [--busy] [--rounds 9] [--chunks 8] [--slice 0.3]

numba's parallel loop joins its threads at the end of every step, so a step waits for a
thread whose core another process holds. Here the main thread and THREADS - 1 helper threads
claim chunks of robots from a shared counter and run the serial kernel on them (it releases
the GIL); the main thread claims the chunks a helper has not woken up for, and waits only for
chunks already claimed. The script first checks that the pool gives the default's bytes over
300 steps, then times the default dispatch (``Simulator._dispatch``), the pool, the serial loop
and CartPoleVectorEnv, N = 4096, in alternating slices of wall time (``bench._timed_once``);
``--busy`` runs a ``while True: pass`` process beside them. docs/benchmarks.md has its figures.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import threading

import gymnasium as gym
import numpy as np

from linefollow.engines.core import _kernels
from linefollow.env.gym_env import LineFollowVectorEnv
from linefollow.tools import bench

N = 4096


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
            res[k] = fn(*bounds[k], *head, scratch[t], *tail)   # scratch row t: thread t's own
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
        fn = sim._bound(name, (0, sim.n, *head, sim._scratch[0], *tail))
        res = pool.run(fn, sim.n, chunks, head, sim._scratch, tail)
        return all(res) if name == "step_auto" else None
    return dispatch


def make(mode: str, dispatch) -> LineFollowVectorEnv:
    env = LineFollowVectorEnv(N)
    if mode == "pool":
        env.sim._dispatch = dispatch.__get__(env.sim)
    elif mode == "serial":
        env.sim._threads_ok = False
    return env


def same_steps(dispatch, steps: int = 300) -> None:
    a, b = make("default", dispatch), make("pool", dispatch)
    a.reset(seed=3)
    b.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(steps):
        act = rng.integers(0, a.single_action_space.n, N)
        ra, rb = a.step(act), b.step(act)
        if not all(np.array_equal(x, y) for x, y in zip(ra[:4], rb[:4])):
            raise SystemExit("the pool's steps differ from the default's")
    print(f"the pool gives the default's observations, rewards and flags over {steps} steps")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--busy", action="store_true", help="a busy process beside the rounds")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--chunks", type=int, default=8)
    ap.add_argument("--slice", type=float, default=0.3, help="seconds per env and round")
    a = ap.parse_args()
    dispatch = pooled_dispatch(ChunkPool(_kernels.THREADS - 1), a.chunks)
    same_steps(dispatch)
    works = {m: bench._stepping(make(m, dispatch), N) for m in ("default", "pool", "serial")}
    works["cartpole"] = bench._stepping(
        gym.make_vec("CartPole-v1", num_envs=N, vectorization_mode="vector_entry_point"), N)
    names = list(works)
    rates: dict = {k: [] for k in names}
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if a.busy else None
    try:
        for r in range(a.rounds):
            for k in names[r % 4:] + names[:r % 4]:
                rates[k].append(bench._timed_once(works[k], a.slice))
    finally:
        if spin is not None:
            spin.kill()
            spin.wait()
    for k in names[:-1]:
        ratio = statistics.median(c / x for c, x in zip(rates["cartpole"], rates[k]))
        print(f"{k}: {statistics.median(rates[k]) / 1e6:.2f} M steps/s, 1/{ratio:.2f} of CartPole")
    print(f"cartpole: {statistics.median(rates['cartpole']) / 1e6:.2f} M steps/s")


if __name__ == "__main__":
    main()
