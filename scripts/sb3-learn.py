"""A short PPO run on make_vec(1024, obs="state") with a setup given as JSON (default
sb3.BENCH_PPO), seed 0: wall time, the mean length and return of its last 100 sampled episodes,
the greedy action and its probability in each of the 8 line states; saves OUT (.zip) for
`linefollow drive --model OUT`.
Run: .venv/bin/python scripts/sb3-learn.py STEPS OUT [SETUP]"""

import json
import sys
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger

from linefollow.common.cache import keep_torch_cache_here
from linefollow.learners import sb3

keep_torch_cache_here()   # torch's compiler cache, not $TMPDIR/torchinductor_USER

steps, out = int(sys.argv[1]), sys.argv[2]
setup = json.loads(sys.argv[3]) if len(sys.argv) > 3 else sb3.BENCH_PPO
model = PPO("MlpPolicy", sb3.make_vec(1024, obs="state"), seed=0, verbose=0, **setup)
model.set_logger(Logger(None, []))
t0 = time.perf_counter()
model.learn(steps)
wall = time.perf_counter() - t0
episodes = list(model.ep_info_buffer)
with torch.no_grad():
    probs = model.policy.get_distribution(torch.arange(8)).distribution.probs.numpy()
print(f"{steps} steps in {wall:.1f} s; last {len(episodes)} episodes: mean length "
      f"{np.mean([e['l'] for e in episodes]):.0f}, return {np.mean([e['r'] for e in episodes]):.0f}")
print(f"greedy action per line state {probs.argmax(1).tolist()}, its probability "
      f"{np.round(probs.max(1), 2).tolist()}")
model.save(out)
