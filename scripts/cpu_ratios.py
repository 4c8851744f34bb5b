"""Steps per second of our envs and CartPole's, timed in alternating slices: ratios that a noisy
machine keeps.

    NUMBA_NUM_THREADS=1 .venv/bin/python scripts/cpu_ratios.py [--n 4096] [--rounds 15]
    .venv/bin/python scripts/cpu_ratios.py --clock wall      # both cores, wall clock

``make bench`` times each side for a while and then the other. On a machine whose speed drifts
(other jobs, a shared host: here the same code's rate moved by 2 x within minutes) the two
sides then see different machines. This script times ours and CartPole's in alternating slices
of ``--slice`` seconds (which goes first alternates too), so that both see the same machine,
and reports the median of the per-round ratios with their range. ``--clock cpu`` (default)
counts the CPU time of the measuring thread (``time.thread_time``), meant for one thread:
set NUMBA_NUM_THREADS=1; ``--clock wall`` counts wall time, for the two-core figure. Random
actions, (auto)resets included, as in ``make bench``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np

import linefollow  # noqa: F401  (registers linefollow/LineFollow-v0)

OURS = "linefollow/LineFollow-v0"


def _single(env_id: str):
    """One block of 1024 steps of one env through gymnasium.make: (step block, steps)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, env.action_space.n, size=1024).tolist()

    def block():
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    return block, len(acts)


def _vector(env_id: str, n: int):
    """One step of a vector env of n: (step, env-steps)."""
    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    batches = [rng.integers(0, envs.single_action_space.n, size=n) for _ in range(16)]
    k = [0]

    def one():
        envs.step(batches[k[0] % 16])
        k[0] += 1

    return one, n


def _slice_rate(step, per: int, seconds: float, clock) -> float:
    t0 = clock()
    k = 0
    while clock() - t0 < seconds:
        step()
        k += per
    return k / (clock() - t0)


def interleaved(ours, theirs, rounds: int, seconds: float, clock) -> dict:
    """Rates of two (step, per) pairs in alternating slices: medians and per-round ratios."""
    for step, _ in (ours, theirs):
        step()                                   # warm-up (compilation, first reset)
    a, b = [], []
    for r in range(rounds):
        pair = (ours, theirs) if r % 2 == 0 else (theirs, ours)
        rates = [_slice_rate(step, per, seconds, clock) for step, per in pair]
        if r % 2:
            rates.reverse()
        a.append(rates[0])
        b.append(rates[1])
    ratio = [x / y for x, y in zip(a, b, strict=True)]
    return {"ours": statistics.median(a), "theirs": statistics.median(b),
            "ratio": statistics.median(ratio), "low": min(ratio), "high": max(ratio)}


def _say(what: str, res: dict, unit: float, suffix: str) -> None:
    r = res["ratio"]
    fmt = (lambda x: f"{x:.2f} x") if r >= 1 else (lambda x: f"1/{1 / x:.2f}")
    print(f"{what}: {res['ours'] / unit:.2f} {suffix}, CartPole {res['theirs'] / unit:.2f} {suffix.split()[0]}: "
          f"median ratio {fmt(r)} (rounds {fmt(res['low'])} to {fmt(res['high'])})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--slice", type=float, default=0.2, help="seconds per timed slice")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    ap.add_argument("--no-single", action="store_true", help="skip the gymnasium.make pair")
    a = ap.parse_args()
    clock = time.thread_time if a.clock == "cpu" else time.perf_counter
    per = "per CPU-s" if a.clock == "cpu" else "per s"
    print(f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', '(unset)')}, clock {a.clock}, "
          f"{a.rounds} rounds of {a.slice} s slices, load average {os.getloadavg()}")
    if not a.no_single:
        res = interleaved(_single(OURS), _single("CartPole-v1"), a.rounds, a.slice, clock)
        _say("gymnasium.make", res, 1e3, f"k steps {per}")
    res = interleaved(_vector(OURS, a.n), _vector("CartPole-v1", a.n), a.rounds, a.slice, clock)
    _say(f"vector env N = {a.n}", res, 1e6, f"M env-steps {per}")


if __name__ == "__main__":
    main()
