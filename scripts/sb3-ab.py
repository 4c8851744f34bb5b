"""The adapter of another commit against this one: the same PPO (sb3.BENCH_PPO) on make_vec(1024)
of each, one untimed round each, then ROUNDS alternating rounds of 65,536 steps; the seconds per
round and their medians. Run: .venv/bin/python scripts/sb3-ab.py REV [ROUNDS]"""

import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger

from linefollow.common.cache import keep_torch_cache_here
from linefollow.learners import sb3

keep_torch_cache_here()   # torch's compiler cache, not $TMPDIR/torchinductor_USER

rev, rounds = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 7
root = Path(__file__).resolve().parent.parent
with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "sb3_rev.py"
    path.write_text(subprocess.run(["git", "-C", str(root), "show", f"{rev}:src/linefollow/sb3.py"],
                                   check=True, capture_output=True, text=True).stdout)
    spec = importlib.util.spec_from_file_location("linefollow._sb3_rev", path)
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)      # its relative imports are this linefollow's

torch.set_num_threads(1)
models = {}
for name, module in ((rev, old), ("this", sb3)):
    models[name] = PPO("MlpPolicy", module.make_vec(1024), seed=0, verbose=0, **sb3.BENCH_PPO)
    models[name].set_logger(Logger(None, []))
    models[name].learn(65536)
times: dict[str, list[float]] = {name: [] for name in models}
load = os.getloadavg()[0]
for _ in range(rounds):
    for name, model in models.items():
        torch.set_num_threads(1)
        t0 = time.perf_counter()
        model.learn(65536)
        times[name].append(time.perf_counter() - t0)
for name, ts in times.items():
    print(f"{name}: median {np.median(ts):.3f} s per round ({', '.join(f'{t:.3f}' for t in ts)})")
print(f"load {load:.2f} before, {os.getloadavg()[0]:.2f} after")
