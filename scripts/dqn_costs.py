"""Where a DQN step's time goes (docs/env-and-dqn.md): the native vector env's step with the
network input for N robots, one gradient step by network and batch size, one epsilon-greedy act
(CPU time of this process, so that other jobs on the machine count less).

    PYTHONPATH=src nice -n 5 .venv/bin/python scripts/dqn_costs.py
"""

import time

import numpy as np
import torch

from linefollow.common.cache import keep_torch_cache_here
from linefollow.config import DQNConfig
from linefollow.env.gym_env import LineFollowVectorEnv
from linefollow.learners import dqn
from linefollow.world.track import load_track

keep_torch_cache_here()   # torch's compiler cache, not $TMPDIR/torchinductor_USER

torch.set_num_threads(1)
t = load_track("race_city")
for n in (1, 8, 32, 128):
    e = LineFollowVectorEnv(n, t, obs="rows", k=4, max_steps=3500)
    e.reset(seed=0); a = np.full(n, 3)
    for _ in range(20): e.step(a)
    t0 = time.process_time(); K = 500
    for _ in range(K): o, *_ = e.step(a); e._fleet.obs.encode(o)
    dt = (time.process_time() - t0) / K
    print(f"env N={n}: {dt*1e6:.0f} us CPU/step, {n/dt:.0f} robot-steps/s")
for hid in ("64,64", "128,128", "256,256"):
  for bs in (64, 128, 256, 512):
    L = dqn.QLearner(200, 7, DQNConfig(hidden=hid, batch_size=bs))
    m = dqn.ReplayMemory(10000, 200); rng = np.random.default_rng(0)
    m.add(rng.integers(0,255,(10000,200)).astype(np.uint8), rng.integers(0,255,(10000,200)).astype(np.uint8), np.zeros(10000,int), np.zeros(10000), np.zeros(10000))
    for _ in range(10): L.update(m.sample(rng, bs))
    t0 = time.process_time(); K = 200
    for _ in range(K): L.update(m.sample(rng, bs))
    print(f"hidden {hid} batch {bs}: {(time.process_time()-t0)/K*1e3:.2f} ms CPU/update")
L = dqn.QLearner(200, 7, DQNConfig())
for n in (1, 32):
    x = np.zeros((n, 200), np.uint8); t0 = time.process_time()
    for _ in range(1000): L.act(x, 0.1, rng)
    print(f"act N={n}: {(time.process_time()-t0)*1e3:.0f} us CPU")
# dqn.Adam against torch.optim.Adam, the same gradient step otherwise (batch 512)
for _ in range(2):
    for name in ("dqn.Adam", "torch.optim.Adam"):
        L = dqn.QLearner(200, 7, DQNConfig(batch_size=512))
        if name == "torch.optim.Adam":
            opt = torch.optim.Adam(L.q_net.parameters(), lr=L.cfg.learning_rate)
            opt.zero_grad = lambda o=opt: torch.optim.Adam.zero_grad(o, set_to_none=True)
            L.optimizer = opt
        for _ in range(10):
            L.update(m.sample(rng, 512))
        t0 = time.process_time()
        for _ in range(200):
            L.update(m.sample(rng, 512))
        print(f"{name}: {(time.process_time() - t0) / 200 * 1e3:.2f} ms CPU/update")
