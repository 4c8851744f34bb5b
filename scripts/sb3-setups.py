"""The SB3 ratio of make bench (sb3.ppo_rates: PPO on make_vec(1024) against DummyVecEnv, three
alternating rounds each, medians) for the bench's PPO before and after issue 11's last round,
and for SB3's default network at the new learning rate, measured one after another twice
(old, default-net, bench, old, ...), with the load average beside each.
Run: nice -n 5 .venv/bin/python scripts/sb3-setups.py [REPEATS]"""

import os
import sys

from linefollow.learners import sb3

SETUPS = {
    "before (SB3's net and learning rate)": {"n_steps": 32, "batch_size": 8192, "n_epochs": 2},
    "SB3's net [64, 64], learning rate 0.003": {"n_steps": 32, "batch_size": 8192, "n_epochs": 2,
                                                "learning_rate": 0.003},
    "the bench's (sb3.BENCH_PPO)": sb3.BENCH_PPO,
}

for _ in range(int(sys.argv[1]) if len(sys.argv) > 1 else 2):
    for name, setup in SETUPS.items():
        load = os.getloadavg()[0]
        r = sb3.ppo_rates(1024, ppo=setup)
        rounds = ", ".join(f"{n / 1e3:.1f} k / {d / 1e3:.1f} k"
                           for n, d in zip(r["native_runs"], r["dummy_runs"]))
        print(f"{name}: native {r['native_steps_per_s'] / 1e3:.1f} k, DummyVecEnv "
              f"{r['dummy_steps_per_s'] / 1e3:.1f} k steps/s, {r['ratio']:.2f} x, round by round "
              f"{', '.join(f'{x:.2f}' for x in r['round_ratios'])} x (rounds {rounds}; "
              f"load {load:.2f} before, {os.getloadavg()[0]:.2f} after)", flush=True)
