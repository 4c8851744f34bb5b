"""How the vector env's threads-or-loop choice (``Simulator._use_threads``) plays out.

    .venv/bin/python scripts/threads_choice.py [--steps 3000] [--runs 2]

Steps a LineFollowVectorEnv of N = 4096 robots at random actions, idle and then beside a
spinning process (``neighbour.busy_neighbour``, as ``make bench``), and counts, from the
steps ``Simulator._clock`` times, how many each path took, their median and mean step, and
how often the path changed. docs/benchmarks.md has its figures.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from linefollow.engines.core.simulator import Simulator
from linefollow.env.gym_env import LineFollowVectorEnv
from linefollow.tools.neighbour import busy_neighbour

N = 4096
PATHS = ("loop", "threads")


def run(env, acts, steps: int, label: str, log: list) -> None:
    log.clear()
    t0 = time.perf_counter()
    for k in range(steps):
        env.step(acts[k % len(acts)])
    per_step = (time.perf_counter() - t0) / steps
    for p, name in enumerate(PATHS):
        d = [dt for k, dt in log if k == p]
        if d:
            print(f"{label}: {name} {len(d)} steps, median {statistics.median(d) * 1e3:.3f} ms,"
                  f" mean {statistics.mean(d) * 1e3:.3f} ms")
    paths = [k for k, _ in log]
    changes = sum(a != b for a, b in zip(paths, paths[1:]))
    print(f"{label}: {changes} changes of path, {per_step * 1e3:.3f} ms a step in all")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--runs", type=int, default=2, help="runs beside the busy process")
    a = ap.parse_args()
    env = LineFollowVectorEnv(N)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [rng.integers(0, env.single_action_space.n, N) for _ in range(64)]
    for k in range(300):     # both paths loaded and timed
        env.step(acts[k % 64])
    log: list = []
    clock = Simulator._clock
    env.sim._clock = lambda k, dt: (log.append((k, dt)), clock(env.sim, k, dt))
    run(env, acts, a.steps, "idle", log)
    with busy_neighbour():
        time.sleep(0.5)
        for r in range(a.runs):
            run(env, acts, a.steps, f"beside a busy process, run {r + 1}", log)


if __name__ == "__main__":
    main()
