"""The gradient racing driver's learning curve against wall time, beside the CEM's (issue 25).

Trains PPO (``--preset race-ppo``'s settings, ``PPOConfig``'s defaults) and the CEM racing
driver (``--preset race-circle``'s settings with the circle, ``--preset race``'s without) on
the same seed, one after the other, keeping a copy of each learner's current driver with its
learning wall and CPU time (PPO: every ``EVERY_STEPS`` steps; CEM: every generation's mean).
After learning, each copy drives race_city greedily from the default start for 3 laps in the
physics it learned in; the CSV has one row per copy, the plot the mean lap of the copies that
lapped 3 times with no line lost, and the laps of the others.

    PYTHONPATH=src .venv/bin/python scripts/wall_curves.py [--circle] [--seed S] [--out DIR]

writes DIR/wall_curves-{circle,plain}-seedS.csv and .png (default DIR: runs/wall-curves);
with ``--only ppo|cem`` one learner's CSV (``...-ppo.csv``, ``...-cem.csv``: two processes can
learn at once), and ``--plot A.csv B.csv`` draws the CSVs given into one plot.

``--training RUN/curve.csv [CEM.csv]`` plots instead what the learners saw while learning: the
fraction of training episodes that lost the line against wall time, from a ``train --algo ppo``
run's ``curve.csv`` and a CSV of a CEM run's generations (columns ``wall_s``, ``lost``).
"""

from __future__ import annotations

import argparse
import copy
import csv
import dataclasses
import time
from pathlib import Path

from linefollow.config import (
    ActionConfig,
    CEMConfig,
    PhysicsConfig,
    PPOConfig,
    RewardConfig,
    SimConfig,
)
from linefollow.driving.drive import drive
from linefollow.learners import cem, ppo, sb3
from linefollow.world.track import load_track

EVERY_STEPS = 100_000   # PPO steps between two kept drivers
LOST_PENALTY = 20.0     # --preset race's and race-ppo's


def sim_config(actions: str, circle: bool) -> SimConfig:
    return SimConfig(actions=ActionConfig(actions=actions),
                     reward=RewardConfig(reward="progress", lost_penalty=LOST_PENALTY),
                     physics=PhysicsConfig(friction_circle=circle))


def learn_ppo(seed: int, circle: bool, steps: int) -> list[tuple[float, float, int, object]]:
    """(wall s, CPU s, steps, policy) every EVERY_STEPS steps and at the end."""
    cfg, sim_cfg = PPOConfig(steps=steps), sim_config(ppo.ACTIONS, circle)
    kept: list = []
    info = ppo.meta(cfg, sim_cfg, seed)

    def on_rollout(point, res):
        if point.steps >= EVERY_STEPS * (len(kept) + 1) or point.steps >= cfg.steps:
            model = res.model
            net = sb3.SB3Model("ppo", copy.deepcopy(model.policy), model.observation_space,
                               model.action_space, info)
            kept.append((point.wall_s, point.cpu_s, point.steps,
                         ppo.PPORacePolicy(net, info, sim_cfg)))

    ppo.train_ppo(cfg, sim_cfg, seed=seed, on_rollout=on_rollout)
    return kept


def learn_cem(seed: int, circle: bool, generations: int | None) -> list[tuple[float, float, int,
                                                                            object]]:
    """(wall s, CPU s, robot steps, policy) of every generation's mean."""
    sim_cfg = sim_config("wheels", circle)
    cfg = CEMConfig()
    if circle:      # --preset race-circle
        cfg = dataclasses.replace(cfg, both_physics=False, circle_horizon_s=40.0, starts=4,
                                  generations=40)
    if generations is not None:
        cfg = dataclasses.replace(cfg, generations=generations)
        sim_cfg = dataclasses.replace(sim_cfg, reward=dataclasses.replace(sim_cfg.reward,
                                                                          lost_penalty=200.0))
    kept: list = []
    t0, c0 = time.perf_counter(), time.process_time()

    def on_generation(gen, res):
        kept.append((time.perf_counter() - t0, time.process_time() - c0, res.steps,
                     cem.policy_from_model(copy.deepcopy(res.model), sim_cfg)))

    cem.train_cem(cfg, sim_cfg, seed=seed, on_generation=on_generation)
    return kept


def evaluate(kept, circle: bool, learner: str) -> list[dict]:
    track = load_track("race_city")
    sim_cfg = sim_config("wheels", circle)
    rows = []
    for wall, cpu, steps, policy in kept:
        rep = drive(track, policy, laps=3, sim_cfg=sim_cfg)
        clean = rep.laps_completed == 3 and rep.line_lost == 0
        rows.append({"learner": learner, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
                     "steps": steps, "laps": rep.laps_completed, "line_lost": rep.line_lost,
                     "mean_lap_s": round(sum(rep.lap_times_s) / 3, 3) if clean else "",
                     "lap_times_s": " ".join(f"{t:.2f}" for t in rep.lap_times_s)})
    return rows


def plot(rows: list[dict], path: Path, title: str) -> None:
    from linefollow.tools.plotting import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for learner, colour in (("ppo", "tab:blue"), ("cem", "tab:orange")):
        mine = [r for r in rows if r["learner"] == learner]
        if not mine:
            continue
        clean = [r for r in mine if r["mean_lap_s"] != ""]
        ax.plot([r["wall_s"] for r in clean], [r["mean_lap_s"] for r in clean], "o-", ms=3,
                color=colour, label=f"{learner}: mean of 3 clean laps")
        lost = [r for r in mine if r["mean_lap_s"] == ""]
        ax.plot([r["wall_s"] for r in lost], [ax.get_ylim()[1] if clean else 100] * len(lost),
                "x", color=colour, label=f"{learner}: lost the line")
    _finish(fig, ax, "greedy lap of race_city [s]", title, path)


def plot_training(paths: list[Path], png: Path, title: str) -> None:
    from linefollow.tools.plotting import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for path, (label, colour) in zip(paths, (("ppo", "tab:blue"), ("cem", "tab:orange"))):
        rows = [r for r in csv.DictReader(path.open()) if r["lost"] not in ("", "nan")]
        ax.plot([float(r["wall_s"]) for r in rows], [100 * float(r["lost"]) for r in rows],
                "-" if label == "ppo" else "o-", ms=3, color=colour, label=f"{label} ({path.name})")
    _finish(fig, ax, "training episodes that lost the line [%]", title, png)


def _finish(fig, ax, ylabel: str, title: str, png: Path) -> None:
    """Both figures' axes against learning wall time, titled and saved."""
    ax.set_xlabel("learning wall time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--circle", action="store_true", help="learn and drive with the friction circle")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/wall-curves"))
    p.add_argument("--only", choices=["ppo", "cem"], default=None, help="one learner only")
    p.add_argument("--ppo-steps", type=int, default=PPOConfig().steps)
    p.add_argument("--cem-generations", type=int, default=None,
                   help="default: the preset's (race-circle 40, race 100)")
    p.add_argument("--plot", type=Path, nargs="+", default=None, metavar="CSV",
                   help="only plot these CSVs of earlier runs into one")
    p.add_argument("--training", type=Path, nargs="+", default=None, metavar="CSV",
                   help="only plot the lost fraction of training episodes: a PPO run's "
                        "curve.csv, then a CEM's (wall_s, lost)")
    a = p.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    name = "circle" if a.circle else "plain"
    if a.training:
        png = a.out / f"training_lost-{name}-seed{a.seed}.png"
        plot_training(a.training, png, f"race_city, {'with' if a.circle else 'without'} the "
                      "friction circle: training episodes")
        print(f"wrote {png}")
        return
    if a.plot:
        rows = [r for f in a.plot for r in csv.DictReader(f.open())]
        for r in rows:
            r["wall_s"] = float(r["wall_s"])
            r["mean_lap_s"] = float(r["mean_lap_s"]) if r["mean_lap_s"] else ""
        png = a.out / f"wall_curves-{name}-seed{a.seed}.png"
        plot(rows, png, f"race_city, seed {a.seed}, {'with' if a.circle else 'without'} the "
             "friction circle")
        print(f"wrote {png}")
        return
    rows = []
    budgets = {"ppo": a.ppo_steps, "cem": a.cem_generations}
    for learner, learn in (("ppo", learn_ppo), ("cem", learn_cem)):
        if a.only in (None, learner):
            rows += evaluate(learn(a.seed, a.circle, budgets[learner]), a.circle, learner)
    path = a.out / f"wall_curves-{name}-seed{a.seed}{'-' + a.only if a.only else ''}.csv"
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot(rows, path.with_suffix(".png"), f"race_city, seed {a.seed}, "
         f"{'with' if a.circle else 'without'} the friction circle")
    print(f"wrote {path} and {path.with_suffix('.png')}")


if __name__ == "__main__":
    main()
