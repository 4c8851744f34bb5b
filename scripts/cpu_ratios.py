"""Steps per CPU-second of our envs and CartPole's, side by side: ratios a loaded machine keeps.

    NUMBA_NUM_THREADS=1 .venv/bin/python scripts/cpu_ratios.py [--n 4096] [--seconds 1]

``make bench`` times wall clock, which other processes' load distorts (a step that waits for a
core counts). This counts the CPU time of the one measuring thread (``time.thread_time``), so
it is meant for one thread: set NUMBA_NUM_THREADS=1 (the vector env's step then runs on the
calling thread). Random actions, (auto)resets included, as in ``make bench``; each figure the
median of 3 runs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np

import linefollow  # noqa: F401  (registers linefollow/LineFollow-v0)


def _rate(step, seconds: float, per: int) -> float:
    step()
    rates = []
    for _ in range(3):
        t0 = time.thread_time()
        k = 0
        while time.thread_time() - t0 < seconds:
            step()
            k += per
        rates.append(k / (time.thread_time() - t0))
    return statistics.median(rates)


def _single(env_id: str, seconds: float) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, env.action_space.n, size=1024).tolist()

    def block():
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    return _rate(block, seconds, len(acts))


def _vector(env_id: str, n: int, seconds: float) -> float:
    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    batches = [rng.integers(0, envs.single_action_space.n, size=n) for _ in range(16)]
    k = [0]

    def one():
        envs.step(batches[k[0] % 16])
        k[0] += 1

    return _rate(one, seconds, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--seconds", type=float, default=1.0)
    a = ap.parse_args()
    ours, cp = _single("linefollow/LineFollow-v0", a.seconds), _single("CartPole-v1", a.seconds)
    print(f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', '(unset)')}, "
          f"load average {os.getloadavg()}")
    print(f"gymnasium.make: {ours / 1e3:.1f} k steps per CPU-s, CartPole {cp / 1e3:.1f} k: "
          f"{ours / cp:.2f} x")
    ours, cp = _vector("linefollow/LineFollow-v0", a.n, a.seconds), _vector("CartPole-v1", a.n,
                                                                              a.seconds)
    print(f"vector env N = {a.n}: {ours / 1e6:.2f} M env-steps per CPU-s, CartPoleVectorEnv "
          f"{cp / 1e6:.2f} M: 1/{cp / ours:.2f}")


if __name__ == "__main__":
    main()
