"""Where the time of the bench's SB3 PPO on make_vec goes: one PPO round (sb3.BENCH_PPO, N =
1024, 65,536 steps) against the same number of steps of the adapter alone (with its
BatchMonitor) and of the native vector env alone, three times each; what is left of a round is
SB3's and torch's, the same on DummyVecEnv. A JSON argument replaces BENCH_PPO, e.g. SB3's own
network and learning rate: '{"n_steps": 32, "batch_size": 8192, "n_epochs": 2}'. With
--profile: then cProfile of one more round (by own time, and by cumulative time).
Run: .venv/bin/python scripts/sb3-split.py [SETUP] [--profile]"""

import cProfile
import json
import pstats
import sys
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger

from linefollow.common.cache import keep_torch_cache_here
from linefollow.learners import sb3

keep_torch_cache_here()   # torch's compiler cache, not $TMPDIR/torchinductor_USER

N = 1024
torch.set_num_threads(1)
venv = sb3.make_vec(N)
venv.reset()
args = [a for a in sys.argv[1:] if a != "--profile"]
setup = json.loads(args[0]) if args else sb3.BENCH_PPO
model = PPO("MlpPolicy", venv, seed=0, verbose=0, **setup)
model.set_logger(Logger(None, []))
steps = 2 * setup["n_steps"]
actions = np.random.default_rng(0).integers(0, 7, (steps, N))
model.learn(steps * N)   # warm-up: numba's kernels, torch's first passes
for _ in range(3):
    t0 = time.perf_counter()
    model.learn(steps * N)
    t1 = time.perf_counter()
    for a in actions:
        venv.step(a)
    t2 = time.perf_counter()
    for a in actions:
        venv.venv.envs.step(a)
    t3 = time.perf_counter()
    print(f"{steps * N} steps: PPO round {t1 - t0:.3f} s; of it at most: adapter + BatchMonitor "
          f"{t2 - t1:.3f} s, of which the native env {t3 - t2:.3f} s; SB3 + torch "
          f"{(t1 - t0) - (t2 - t1):.3f} s")
if "--profile" in sys.argv:
    profile = cProfile.Profile()
    profile.runcall(model.learn, steps * N)
    pstats.Stats(profile).sort_stats("tottime").print_stats(25)
    pstats.Stats(profile).sort_stats("cumulative").print_stats(40)
