"""Try DQNConfig settings on seeds (docs/env-and-dqn.md, "Choosing the defaults").

For each seed: ``train_dqn`` with the given settings, timed (wall and this process's CPU), then a
3-lap greedy drive of race_city from the default start; prints seed, wall s, CPU s, laps,
line lost, gradient steps, training episodes.

    PYTHONPATH=src nice -n 5 .venv/bin/python scripts/dqn_try.py '{"num_envs": 32}' 0,1,2
"""

import json
import sys
import time

from linefollow.config import DQNConfig
from linefollow.driving.drive import drive
from linefollow.learners import dqn
from linefollow.world.track import load_track

kw = json.loads(sys.argv[1])
seeds = [int(s) for s in sys.argv[2].split(",")] if len(sys.argv) > 2 else [0, 1, 2]
t = load_track("race_city")
res = []
for s in seeds:
    cfg = DQNConfig(**kw)
    t0 = time.perf_counter(); c0 = time.process_time()
    r = dqn.train_dqn(t, cfg, seed=s)
    w = time.perf_counter() - t0; c = time.process_time() - c0
    rep = drive(t, dqn.policy_from_model(r.model), laps=3)
    res.append((s, round(w, 1), round(c, 1), rep.laps_completed, rep.line_lost))
    print(s, f"{w:.1f}s wall {c:.1f}s cpu", rep.laps_completed, rep.line_lost, r.gradient_steps, len(r.episodes), flush=True)
print("RESULT", json.dumps(kw), res, flush=True)
