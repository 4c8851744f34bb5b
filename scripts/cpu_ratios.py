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

import linefollow  # noqa: F401  (registers linefollow/LineFollow-v0)
from linefollow import bench

OURS = bench.ENV_ID


def _slice_rate(work, seconds: float, clock) -> float:
    """Steps per second of ``work()`` (which returns the steps it took) over ``seconds``."""
    t0 = clock()
    k = 0
    while clock() - t0 < seconds:
        k += work()
    return k / (clock() - t0)


def interleaved(ours, theirs, rounds: int, seconds: float, clock) -> dict:
    """Rates of two works (``bench._*_work``: warmed up, each call returns its steps) in
    alternating slices: medians and per-round ratios."""
    a, b = [], []
    for r in range(rounds):
        pair = (ours, theirs) if r % 2 == 0 else (theirs, ours)
        rates = [_slice_rate(work, seconds, clock) for work in pair]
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
        res = interleaved(bench._single_env_work(OURS)[0],
                          bench._single_env_work(bench.CARTPOLE_ID)[0], a.rounds, a.slice, clock)
        _say("gymnasium.make", res, 1e3, f"k steps {per}")
    res = interleaved(bench._vector_env_work(OURS, a.n)[0],
                      bench._vector_env_work(bench.CARTPOLE_ID, a.n)[0], a.rounds, a.slice, clock)
    _say(f"vector env N = {a.n}", res, 1e6, f"M env-steps {per}")


if __name__ == "__main__":
    main()
