"""Train one learner from ``linefollow train``'s options and write its run folder.

One set of options for every learner (``add_options``); ``--algo`` chooses which, and the
options of the other learners are refused (``refuse_other_learners_options``). Each learner's
module is the algorithm alone (``learners.qlearning``, ``learners.qspeed``, ``learners.dqn``,
``learners.cem``); here its options become its config, and its result is written by
``records.trainrun.TrainingRun``. The ``train`` command (``cli.commands.train``), ``train
--seeds`` and sweeps' trials (``sweeps.trials``) all call ``train``.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import sys
import time
from pathlib import Path

from linefollow import __version__, argtypes
from linefollow.common.errors import LinefollowError
from linefollow.config import CEMConfig, DQNConfig, PPOConfig, QLearningConfig, SpeedQConfig
from linefollow.options import (
    MAX_ROBOTS,
    add_config_options,
    add_sim_options,
    add_track_options,
    config_from_options,
    load_track_from,
    replace_options,
    safe_name,
    sim_config_from_options,
)

ALGOS = ("qlearning", "q-speed", "dqn", "double-dqn", "cem", "ppo")


def add_options(p) -> None:
    """Every option of ``linefollow train`` on the parser ``p``."""
    add_track_options(p)
    from linefollow import presets

    p.add_argument("--preset", default=None, metavar="NAME",
                   help="a named set of the options below; options given explicitly override "
                        "it. " + presets.describe())
    p.add_argument("--algo", default=None, choices=list(ALGOS),
                   help="learning algorithm (default: qlearning, the original's; q-speed: the "
                        "original's speed learner Speed_4, 30 line x speed states, 10 actions, "
                        "100-step episodes by default; cem: the racing driver of --preset race; ppo: "
                        "a racing driver learned by Stable-Baselines3 PPO, --preset race-ppo)")
    p.add_argument("--seed", type=argtypes.seed, default=0, help="random seed (default: 0)")
    p.add_argument("--seeds", default=None, metavar="1..K",
                   help="train several seeds at once (1..K, or a comma list such as 1,2,5): "
                        "runs DIR/seed<S>/ and DIR/summary.json, DIR from --out "
                        "(default: runs/<algo>-<track>-seeds)")
    p.add_argument("--jobs", type=argtypes.int_in(1, 1024), default=None, metavar="J",
                   help="with --seeds: processes training at the same time (default: CPUs)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run folder (default: runs/<algo>-<track>-seed<S>)")
    p.add_argument("--num-envs", type=argtypes.int_in(1, MAX_ROBOTS), default=None, metavar="N",
                   help="robots learning in parallel on one table (default: 1, the original; "
                        f"dqn: {DQNConfig().num_envs}; ppo: {PPOConfig().num_envs})")
    p.add_argument("--backend", choices=["numba", "numpy"], default=None,
                   help="simulator implementation (default: numba when installed)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    add_config_options(p, QLearningConfig)
    add_config_options(p, SpeedQConfig, prefix="q-speed-", skip=("max_steps",))
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="dqn, ppo: learning budget in environment steps (default: "
                        f"{DQNConfig().steps}; ppo: {PPOConfig().steps})")
    from linefollow.config import OBS_MODES

    p.add_argument("--obs", choices=list(OBS_MODES), default=None,
                   help="dqn: network input, the last k camera rows, one row, or the line state "
                        "(default: rows)")
    add_config_options(p, DQNConfig, prefix="dqn-",
                       skip=("steps", "obs", "num_envs", "max_steps", "random_start", "double"))
    add_config_options(p, CEMConfig, prefix="cem-")
    add_config_options(p, PPOConfig, prefix="ppo-", skip=("steps", "num_envs"))
    add_sim_options(p)


def prepare(args) -> None:
    """Fill in what the options leave to a preset or a default; refuse the options of another
    learner than ``--algo``'s."""
    from linefollow import presets

    presets.apply(args)
    args.algo = args.algo or "qlearning"
    if args.num_envs is None and args.algo not in ("dqn", "double-dqn", "ppo"):
        args.num_envs = 1                            # the DQN's default is its config's
    refuse_other_learners_options(args)


def train(args) -> int:
    """Train the learner of ``args.algo`` into ``args.out``; the exit code."""
    prepare(args)
    if args.algo in ("dqn", "double-dqn"):
        return _run_dqn(args)
    if args.algo == "cem":
        return _run_cem(args)
    if args.algo == "ppo":
        return _run_ppo(args)
    return _run_tabular(args)


# -- which learner reads which option ------------------------------------------------------------


def _options_of_learners() -> dict[str, set[str]]:
    """algo -> the option destinations of ``train`` that it reads (besides track and sim)."""
    names = lambda cls, prefix="": {prefix + f.name for f in dataclasses.fields(cls)}  # noqa: E731
    episode = {"max_steps", "random_start"}          # shared by the learners with episodes
    table = names(QLearningConfig) - episode
    dqn = names(DQNConfig, "dqn_") | {"steps", "obs"} | episode
    return {"qlearning": table | episode, "q-speed": table | episode | names(SpeedQConfig, "q_speed_"),
            "dqn": dqn, "double-dqn": dqn, "cem": names(CEMConfig, "cem_"),
            "ppo": (names(PPOConfig, "ppo_") - {"ppo_steps", "ppo_num_envs"}) | {"steps"}}


def refuse_other_learners_options(args) -> None:
    """``train --algo dqn --alpha 0.5`` is one error line, not a silently ignored option."""
    uses = _options_of_learners()
    every = set().union(*uses.values())
    given = sorted(d for d in every - uses.get(args.algo, every) if getattr(args, d, None) is not None)
    if given:
        opts = ", ".join("--" + d.replace("_", "-") for d in given)
        raise LinefollowError(f"{opts}: not an option of --algo {args.algo} (see linefollow "
                              "train --help for which learner reads which option)")


def _default_out(args, track) -> Path:
    return args.out or Path("runs") / f"{args.algo}-{safe_name(track.name)}-seed{args.seed}"


def _interrupted_note(result) -> str:
    return " (interrupted: saved what was learned)" if result.interrupted else ""


# -- qlearning, q-speed --------------------------------------------------------------------------


def _speed_config(args) -> SpeedQConfig | None:
    """q-speed's settings (its episodes are 100 steps unless --max-steps says otherwise)."""
    if args.algo != "q-speed":
        return None
    from linefollow.learners import qspeed

    qspeed.check_options(args)
    return config_from_options(args, SpeedQConfig, "q-speed-")


def _tabular_setup(args):
    """(Q-learning config, q-speed config or None, sim config, track, the learner's task)."""
    speed_cfg = _speed_config(args)
    base = QLearningConfig(max_steps=speed_cfg.max_steps) if speed_cfg else None
    cfg = config_from_options(args, QLearningConfig, base=base)
    sim_cfg = sim_config_from_options(args)
    if sim_cfg.actions.actions != "steer":
        raise LinefollowError(f"--actions {sim_cfg.actions.actions}: the tabular learners "
                              f"(--algo {args.algo}) have their own discrete actions only "
                              "(--actions steer)")
    track = load_track_from(args)
    task = None
    if speed_cfg is not None:
        from linefollow.learners import qspeed

        task = qspeed.task(speed_cfg, sim_cfg, track)
    return cfg, speed_cfg, sim_cfg, track, task


def _tabular_progress(bar):
    """The on_episode callback that shows the last 100 episodes on the progress bar."""
    recent: collections.deque = collections.deque(maxlen=100)   # their steps
    laps: collections.deque = collections.deque(maxlen=100)     # and laps
    total = [0]            # steps of the episodes in ``recent``: a sum kept, not redone
    rate_from: list = []   # (time, steps) at the first finished episode: set-up is not counted

    def on_episode(ep, res):
        if len(recent) == recent.maxlen:
            total[0] -= recent[0]
        recent.append(ep.steps)
        laps.append(ep.laps)
        total[0] += ep.steps
        if bar is not None and bar.due(len(res.episodes)):
            steps = total[0] / len(recent)
            bar.update(len(res.episodes),
                       f"eps {ep.epsilon:.3f} | last 100: steps/ep {steps:.0f}, most laps "
                       f"{max(laps)}"
                       f" | {_rate(rate_from, res.steps)}", elapsed=res.wall_time_s,
                       mean_return=res.metrics.mean_return())

    return on_episode


def _run_tabular(args) -> int:
    """``linefollow train`` (--algo qlearning or q-speed): learn a Q-table, write the run folder."""
    from linefollow.common.progress import Progress
    from linefollow.learners.qlearning import train_qlearning
    from linefollow.policies import table_policy
    from linefollow.records.trainrun import TrainingRun

    cfg, speed_cfg, sim_cfg, track, task = _tabular_setup(args)
    bar = None if args.quiet else Progress(cfg.episodes, "train")
    config = {"algo": args.algo, "track": args.track, "scale": args.scale, "seed": args.seed,
              "num_envs": args.num_envs, "qlearning": dataclasses.asdict(cfg),
              **({"q_speed": dataclasses.asdict(speed_cfg)} if speed_cfg else {}),
              "sim": dataclasses.asdict(sim_cfg), "version": __version__}
    with TrainingRun(_default_out(args, track), config) as run:
        try:
            result = train_qlearning(track, cfg, sim_cfg, seed=args.seed,
                                     num_robots=args.num_envs, on_episode=_tabular_progress(bar),
                                     backend=args.backend, task=task, metrics=run.metrics)
        finally:
            _close(bar)
        table_path = run.path("q_table.npy")
        result.table.save(table_path)
        run.write_text("q_table.txt", result.table.to_text())
        policy = table_policy(table_path, config, sim_cfg)
        greedy = _greedy(args, track, policy, sim_cfg)
        run.save({"track": track.name, "seed": args.seed, "algo": args.algo,
                  "num_envs": args.num_envs, **result.records(), "greedy": greedy})
    r = result.records()
    print(f"learned {r['episodes']} episodes, {r['steps']} steps ({r['simulated_time_s']:.0f} s "
          f"simulated) in {result.wall_time_s:.2f} s{_interrupted_note(result)}")
    print(result.table.to_text(), end="")
    _report_end(run, greedy, f"--q-table {run.out}/q_table.npy")
    return 130 if result.interrupted else 0


def _close(bar) -> None:
    if bar is not None:
        bar.close()


def _greedy(args, track, policy, sim_cfg) -> dict:
    """The greedy drive of the saved driver (tools.greedy), with a line while it drives."""
    from linefollow.tools import greedy

    if not args.quiet:
        print(f"driving the learned driver greedily: {greedy.GREEDY_LAPS} laps of {track.name}",
              file=sys.stderr, flush=True)
    return greedy.evaluate(track, policy, sim_cfg)


def _report_end(run, greedy: dict, source: str) -> None:
    """The run's last lines: the greedy drive, what was saved, what to run next."""
    from linefollow.tools import greedy as greedy_drive

    print(greedy_drive.summary(greedy))
    print(run.saved())
    print(greedy_drive.next_commands(run.out, source))


def _rate(start: list, steps: int) -> str:
    """Steps per second since the first call (which only records its time and step count)."""
    now = time.perf_counter()
    if not start:
        start.extend((now, steps))
        return "- steps/s"
    return f"{(steps - start[1]) / max(now - start[0], 1e-9):.0f} steps/s"


# -- dqn, double-dqn -----------------------------------------------------------------------------


def dqn_config(args) -> DQNConfig:
    """The DQN's config from ``train``'s options (--dqn-*, and the ones it shares)."""
    cfg = config_from_options(args, DQNConfig, "dqn-")
    changes = {"double": args.algo == "double-dqn"}
    for name in ("steps", "obs", "max_steps", "random_start", "num_envs"):
        v = getattr(args, name, None)
        if v is not None:
            changes[name] = v
    return replace_options(cfg, changes)


def _dqn_progress(bar, cfg, report, metrics):
    """(on_episode, on_progress): the last 20 episodes on the bar, each one to a sweep's report."""
    recent: list = []

    def on_episode(log, res):
        recent.append(log)
        del recent[:-20]
        if report is not None:
            report(log, res)

    def on_progress(step, res):
        if bar is not None and recent:
            laps = sum(e.laps for e in recent) / len(recent)
            steps = sum(e.steps for e in recent) / len(recent)
            bar.update(step, f"eps {cfg.epsilon(step):.3f} steps/ep {steps:.0f} laps/ep {laps:.1f} "
                             f"| {step / max(res.wall_time_s, 1e-9):.0f} steps/s",
                       elapsed=res.wall_time_s, mean_return=metrics.mean_return())

    return on_episode, on_progress


def _run_dqn(args) -> int:
    """``linefollow train --algo dqn|double-dqn``: learn, then write the run folder."""
    from linefollow.common.progress import Progress
    from linefollow.learners import dqn
    from linefollow.policies import policy_from_model
    from linefollow.records.trainrun import TrainingRun

    dqn._torch()   # one line saying how to install torch, before anything is built
    cfg = dqn_config(args)
    sim_cfg = sim_config_from_options(args)
    dqn.discrete_actions(sim_cfg)
    track = load_track_from(args)
    bar = None if args.quiet else Progress(cfg.steps, f"train {args.algo}")
    config = {"algo": args.algo, "track": args.track, "scale": args.scale, "seed": args.seed,
              "num_envs": cfg.num_envs, "dqn": dataclasses.asdict(cfg),
              "sim": dataclasses.asdict(sim_cfg), "version": __version__}
    with TrainingRun(_default_out(args, track), config) as run:
        on_episode, on_progress = _dqn_progress(bar, cfg, getattr(args, "report_episode", None),
                                                run.metrics)
        try:
            result = dqn.train_dqn(track, cfg, sim_cfg, seed=args.seed, on_episode=on_episode,
                                   on_progress=on_progress, backend=args.backend,
                                   metrics=run.metrics)
            if bar is not None and bar.shown != result.steps:   # not the last line again
                bar.update(result.steps, force=True, elapsed=result.wall_time_s,
                           mean_return=run.metrics.mean_return())
        finally:
            _close(bar)
        model = dict(result.model, track_spec=args.track, scale=args.scale)
        dqn.save_model(model, run.path("model.pt"))
        greedy = _greedy(args, track, policy_from_model(model, sim_cfg), sim_cfg)
        run.save({"track": track.name, "seed": args.seed, "algo": args.algo,
                  "num_envs": cfg.num_envs, **result.records(), "greedy": greedy})
    r = result.records()
    print(f"learned {r['steps']} steps, {r['episodes']} episodes, {r['gradient_steps']} gradient "
          f"steps in {r['learning_time_s']:.1f} s ({r['steps_per_second']} steps/s)"
          f"{_interrupted_note(result)}")
    _report_end(run, greedy, f"--model {run.out}/model.pt")
    return 130 if result.interrupted else 0


# -- cem -----------------------------------------------------------------------------------------


def _run_cem(args) -> int:
    """``linefollow train --algo cem`` (``--preset race``): learn, then write the run folder."""
    from linefollow.common.progress import Progress
    from linefollow.learners import cem, dqn
    from linefollow.policies import policy_from_model
    from linefollow.records.trainrun import TrainingRun

    cfg = config_from_options(args, CEMConfig, "cem-")
    sim_cfg = sim_config_from_options(args)
    tracks = cem.check_config(cfg, sim_cfg, args.scale)
    dqn._torch()    # model.pt is a torch file: fail before learning, not after
    # CPU time per generation: a steady estimate when other jobs share the cores
    bar = None if args.quiet else Progress(cfg.generations, "train cem", clock="cpu")
    # the first training track: the one the run's greedy drive (and a later drive) laps
    config = {"algo": "cem", "track": cem.track_names(cfg.tracks)[0], "scale": args.scale,
              "seed": args.seed,
              "preset": getattr(args, "preset", None), "cem": dataclasses.asdict(cfg),
              "sim": dataclasses.asdict(sim_cfg), "version": __version__}
    with TrainingRun(args.out or f"runs/cem-seed{args.seed}", config) as run:
        t0 = time.perf_counter()

        def on_generation(gen, res):
            cem.log_generation(run.metrics, gen, res.steps, time.perf_counter() - t0)
            if bar is not None:
                bar.update(gen.generation + 1, f"return best {gen.best:.1f} mean {gen.mean:.1f} "
                                               f"m, lost {100 * gen.lost:.0f} %")

        try:
            result = cem.train_cem(cfg, sim_cfg, seed=args.seed, on_generation=on_generation,
                                   backend=args.backend, scale=args.scale)
        finally:
            _close(bar)
        dqn.save_model(result.model, run.path("model.pt"))
        run.write_text("generations.csv", result.generations_csv())
        run.write_text("last_means.json", json.dumps(cem.means_json(result)) + "\n")
        greedy = _greedy(args, tracks[0], policy_from_model(result.model, sim_cfg), sim_cfg)
        run.save({"algo": "cem", "seed": args.seed, **result.records(), "greedy": greedy},
                 result.episodes_csv())
    r = result.records()
    print(f"learned {r['generations']} generations, {r['steps']:,} robot steps in "
          f"{r['learning_time_s']:.1f} s ({r['cpu_time_s']:.1f} CPU s){_interrupted_note(result)}; "
          f"last generation: mean return {r['last_mean_return']} m, best {r['last_best_return']} m")
    print(selection_line(r.get("selection"), cfg.select))
    _report_end(run, greedy, f"--model {run.out}/model.pt")
    return 130 if result.interrupted else 0


def selection_line(sel: dict | None, select: int) -> str:
    """Which generation's mean the racing run kept, and why (records.json ``selection``)."""
    if not sel:
        return "kept: the search's last mean (interrupted before the selection)"
    checked = sel.get("checked") or []
    first = checked[0]["generation"] if checked else "?"
    last = checked[-1]["generation"] if checked else "?"
    g = sel["chosen_generation"]
    if not sel.get("clean"):
        return (f"kept generation {g}, the last: none of generations {first}-{last} drove 3 clean "
                f"laps of {sel['track']} in every training physics")
    row = next((c for c in checked if c["generation"] == g), {"slowest_lap_s": []})
    times = [t for t in row["slowest_lap_s"] if t is not None]
    # learners.cem._physics: without the friction circle, then with it (--cem-both-physics)
    names = ["without the friction circle", "with it"] if len(times) == 2 else [""] * len(times)
    laps = ", ".join(f"{t:.2f} s {n}".rstrip() for t, n in zip(times, names))
    return (f"kept generation {g}: of the last {len(checked)} (generations {first}-{last}, "
            f"--cem-select {select}), the fastest that drove 3 clean laps of {sel['track']} in "
            f"every training physics (its slowest lap: {laps})")


# -- ppo -----------------------------------------------------------------------------------------


def ppo_config(args) -> PPOConfig:
    """PPO's config from ``train``'s options (--ppo-*, and --steps, --num-envs)."""
    cfg = config_from_options(args, PPOConfig, "ppo-")
    changes = {name: getattr(args, name) for name in ("steps", "num_envs")
               if getattr(args, name, None) is not None}
    return replace_options(cfg, changes)


def _ppo_progress(bar, metrics):
    """on_rollout: the rollout on the bar and in TensorBoard."""
    def on_rollout(point, res):
        for tag, value in (("rollout/ep_rew_mean", point.mean_return),
                           ("rollout/ep_len_mean", point.length),
                           ("charts/lost_fraction", point.lost), ("charts/std", point.std),
                           ("charts/SPS", point.steps / max(point.wall_s, 1e-9))):
            if value == value:        # a rollout in which no episode ended has no mean: nan
                metrics.scalar(tag, value, point.steps)
        if bar is not None:
            bar.update(point.steps, f"return {point.mean_return:.1f} m, lost "
                                    f"{100 * point.lost:.0f} % | {point.steps / max(point.cpu_s, 1e-9):.0f}"
                                    " steps/CPU-s")

    return on_rollout


def _run_ppo(args) -> int:
    """``linefollow train --algo ppo`` (``--preset race-ppo``): learn, then write the run folder."""
    from linefollow.common.progress import Progress
    from linefollow.learners import ppo
    from linefollow.policies import model_policy
    from linefollow.records.trainrun import TrainingRun

    cfg = ppo_config(args)
    sim_cfg = sim_config_from_options(args)
    ppo.check_sim(sim_cfg)
    from linefollow.world.track import load_track

    track = load_track(cfg.track)
    bar = None if args.quiet else Progress(cfg.steps, "train ppo", clock="cpu")
    config = {"algo": "ppo", "track": cfg.track, "scale": None, "seed": args.seed,
              "preset": getattr(args, "preset", None), "num_envs": cfg.num_envs,
              "ppo": dataclasses.asdict(cfg), "sim": dataclasses.asdict(sim_cfg),
              "version": __version__}
    with TrainingRun(args.out or f"runs/ppo-seed{args.seed}", config) as run:
        try:
            result = ppo.train_ppo(cfg, sim_cfg, seed=args.seed,
                                   on_rollout=_ppo_progress(bar, run.metrics), backend=args.backend)
        finally:
            _close(bar)
        model_path = run.path("model.zip")
        ppo.save_model(result.model, model_path, ppo.meta(cfg, sim_cfg, args.seed))
        run.write_text("curve.csv", result.curve_csv())
        if result.checkpoints:
            run.path("last_policies.npz").write_bytes(ppo.checkpoints_npz(result))
        greedy = _greedy(args, track, model_policy(model_path, sim_cfg), sim_cfg)
        run.save({"algo": "ppo", "seed": args.seed, "track": track.name, **result.records(),
                  "greedy": greedy}, result.episodes_csv())
    r = result.records()
    print(f"learned {r['steps']:,} steps, {r['rollouts']} rollouts in {r['learning_time_s']:.1f} s "
          f"({r['cpu_time_s']:.1f} CPU s){_interrupted_note(result)}; last rollout: mean return "
          f"{r['last_mean_return']} m, {100 * (r['last_lost_fraction'] or 0):.0f} % of its "
          "episodes lost the line")
    _report_end(run, greedy, f"--model {run.out}/model.zip")
    return 130 if result.interrupted else 0
