"""The pixel learner's learning curve against wall time (issue 14).

Double DQN with ``DQNConfig``'s defaults on race_city, seeds 0-2. Every 5,000 environment steps
a copy of the online network is kept (with the learning wall time then); after learning, each
copy drives race_city greedily from the default start for 3 laps, and the curve shows the
simulated seconds it drove before it first lost the line (3 laps: about 268 s).

    PYTHONPATH=src .venv/bin/python scripts/dqn_wall_curve.py [docs/dqn-wall-curve.png]
"""

from __future__ import annotations

import copy
import os
import sys

from linefollow.config import DQNConfig, SimConfig
from linefollow.driving.drive import drive
from linefollow.learners import dqn
from linefollow.tools.plotting import _pyplot
from linefollow.world.track import load_track

EVERY = 5000          # environment steps between two kept networks
SEEDS = (0, 1, 2)


def learn(track, seed: int) -> list[tuple[float, int, object]]:
    """(learning wall s, steps, network copy) every EVERY steps, and at the end."""
    kept = []

    def on_progress(step, res):
        if step // EVERY > len(kept):
            kept.append((res.wall_time_s, step, copy.deepcopy(res.q_net)))

    res = dqn.train_dqn(track, DQNConfig(), seed=seed, on_progress=on_progress)
    if kept[-1][1] != res.steps:                 # the last progress report was not at the end
        kept.append((res.wall_time_s, res.steps, copy.deepcopy(res.q_net)))
    return kept


def on_line_s(track, net) -> float:
    """Simulated seconds of a 3-lap greedy drive before the line is first lost."""
    cfg = DQNConfig()
    policy = dqn.DQNPolicy(net, cfg.obs, cfg.k, SimConfig())
    frames: list = []
    rep = drive(track, policy, laps=3, trajectory=frames)
    lost = [t for t, _x, _y, _yaw, state in frames if state == 7]
    return lost[0] if lost else rep.simulated_time_s


def main(out: str) -> None:
    track = load_track("race_city")
    load = os.getloadavg()[0]
    print(f"load average (1 min) at the start: {load:.2f}")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for seed in SEEDS:
        points = [(wall, steps, on_line_s(track, net)) for wall, steps, net in learn(track, seed)]
        for wall, steps, s in points:
            print(f"seed {seed}: {steps} steps, {wall:.1f} s learning wall: {s:.1f} s on the line",
                  flush=True)
        ax.plot([p[0] for p in points], [p[2] for p in points], "o-", label=f"seed {seed}")
    ax.axhline(points[-1][2], color="grey", lw=0.8, ls=":")
    ax.set_xlabel(f"learning wall time [s] (2 shared cores, load average {load:.1f} at the start)")
    ax.set_ylabel("greedy drive: s on the line\nbefore it is first lost (3 laps)")
    ax.set_title("Double DQN from camera rows, defaults: race_city, default start")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}; load average (1 min) at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/dqn-wall-curve.png")
