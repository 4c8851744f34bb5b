"""Steps per second of our envs and CartPole's, timed in alternating slices: ratios that a noisy
machine keeps.

    NUMBA_NUM_THREADS=1 .venv/bin/python scripts/cpu_ratios.py [--n 4096] [--rounds 15]
    .venv/bin/python scripts/cpu_ratios.py --clock wall      # both cores, wall clock

``make bench``'s alternating rounds (``bench._alternating``: ours and CartPole's in turn, which
goes first alternating too, the median of the per-round ratios with their range), with more
rounds and a choice of clock: ``--clock cpu`` (default) counts the CPU time of the measuring
thread (``time.thread_time``), which other processes' load distorts less, and is meant for one
thread: set NUMBA_NUM_THREADS=1; ``--clock wall`` counts wall time, for the two-core figure.
Random actions, (auto)resets included, as in ``make bench``.
"""

from __future__ import annotations

import argparse
import os
import time

import linefollow  # noqa: F401  (registers linefollow/LineFollow-v0)
from linefollow.tools import bench

OURS = bench.ENV_ID


def _say(what: str, res: dict, unit: float, suffix: str) -> None:
    """One line of ``bench._alternating``'s result."""
    r = res["ratio"]
    fmt = (lambda x: f"{x:.2f} x") if r >= 1 else (lambda x: f"1/{1 / x:.2f}")
    print(f"{what}: {res['linefollow'] / unit:.2f} {suffix}, CartPole "
          f"{res['cartpole'] / unit:.2f} {suffix.split()[0]}: median ratio {fmt(r)} "
          f"(rounds {fmt(res['ratio_low'])} to {fmt(res['ratio_high'])})")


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
        res = bench._alternating(bench._single_env_work(OURS)[0],
                                 bench._single_env_work(bench.CARTPOLE_ID)[0], a.slice, a.rounds,
                                 clock)
        _say("gymnasium.make", res, 1e3, f"k steps {per}")
    res = bench._alternating(bench._vector_env_work(OURS, a.n)[0],
                             bench._vector_env_work(bench.CARTPOLE_ID, a.n)[0], a.slice, a.rounds,
                             clock)
    _say(f"vector env N = {a.n}", res, 1e6, f"M env-steps {per}")


if __name__ == "__main__":
    main()
