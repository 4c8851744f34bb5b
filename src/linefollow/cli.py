"""The ``linefollow`` command line.

Each sub-command is a module with ``add_parser(subparsers)`` and ``run(args) -> int``; the core
ones live here, the others (ROS, benchmarks, ...) are listed in ``_EXTRA`` and imported only
when used, so ``linefollow train`` never imports torch or rospy.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import os
import signal
import sys
from pathlib import Path

from . import __version__, argtypes
from .config import (
    MAX_DRIVE_TIME_S,
    MAX_SEED,
    ActionConfig,
    CameraConfig,
    PhysicsConfig,
    QLearningConfig,
    RewardConfig,
    SimConfig,
    SpeedQConfig,
)
from .errors import LinefollowError
from .trials import TABULAR

# name -> (module, one-line help): sub-commands implemented in their own modules. Each module
# must import nothing heavy at import time (torch, rospy): it is imported to build --help.
_EXTRA: dict[str, tuple[str, str]] = {
    "ros": (".ros.cli", "run the agent or the simulator as ROS 1 nodes"),
    "replay": (".ros.replay", "feed a bag's camera frames through perception and a policy"),
    "calibrate": (".calibrate", "fit the simulator's physical parameters to the Gazebo lap times"),
    "compare": (".compare", "every driver on the same tracks, in one table"),
    "bench": (".bench", "benchmarks: steps per second, reset time, training wall time, memory"),
    "limit": (".limit", "the track's minimum lap time: a point mass on the centreline"),
    "sweep": (".sweep", "train and evaluate over grids of options, seeds and tracks on Ray Tune"),
}


# Bounds of options that are not config fields: robots in one simulator (memory grows with it), laps
# of one drive, seeds in one --seeds list.
MAX_ROBOTS = 65536
MAX_LAPS = 10_000
MAX_SEEDS = 100_000


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad option as one line (no usage dump) and exits 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# -- config <-> options ------------------------------------------------------------------------


def add_config_options(parser: argparse.ArgumentParser, cls, prefix: str = "",
                       skip: tuple[str, ...] = ()) -> None:
    """One option per field of a config dataclass, with its help text and default."""
    group = parser.add_argument_group(f"{cls.__name__} ({cls.__doc__.splitlines()[0]})")
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.metadata.get("help"):
            continue
        opt = "--" + prefix + f.name.replace("_", "-")
        dest = prefix.replace("-", "_") + f.name
        default = f.default
        if isinstance(default, bool):
            group.add_argument(opt, dest=dest, action=argparse.BooleanOptionalAction, default=None,
                               help=f"{f.metadata['help']} (default: {default})")
        else:
            group.add_argument(opt, dest=dest, type=type(default), default=None, metavar="X",
                               help=f"{f.metadata['help']} (default: {default:g})"
                               if isinstance(default, float) else f"{f.metadata['help']} (default: {default})")


def config_from_options(args: argparse.Namespace, cls, prefix: str = "", base=None):
    """The config of ``cls`` with every option the user gave applied over ``base``."""
    base = base if base is not None else cls()
    changes = {}
    for f in dataclasses.fields(cls):
        v = getattr(args, prefix.replace("-", "_") + f.name, None)
        if v is not None:
            changes[f.name] = v
    return dataclasses.replace(base, **changes)


def sim_config_from_options(args, base: SimConfig | None = None) -> SimConfig:
    base = base or SimConfig()
    physics = PhysicsConfig.ideal() if getattr(args, "ideal", False) else base.physics
    return dataclasses.replace(
        base,
        camera=config_from_options(args, CameraConfig, "camera-", base.camera),
        actions=config_from_options(args, ActionConfig, "", base.actions),
        physics=config_from_options(args, PhysicsConfig, "", physics),
        reward=config_from_options(args, RewardConfig, "", base.reward),
    )


def add_sim_options(parser) -> None:
    add_config_options(parser, ActionConfig)
    add_config_options(parser, CameraConfig, prefix="camera-")
    parser.add_argument("--ideal", action="store_true",
                        help="purely kinematic simulator: every PhysicsConfig effect off "
                             "(options below still apply on top)")
    add_config_options(parser, PhysicsConfig)
    add_config_options(parser, RewardConfig)


def add_track_options(parser, default: str | None = "race_city") -> None:
    parser.add_argument("--track", default=default, metavar="T",
                        help="race_city, race_city_inner, random:SEED or a PNG drawing "
                             f"(default: {default or 'the one the table was trained on, else race_city'})")
    parser.add_argument("--scale", type=float, default=None, metavar="M",
                        help="metres per pixel of a PNG drawing given as --track")


def load_track_from(args, fallback: str = "race_city"):
    from .track import load_track

    return load_track(args.track or fallback, args.scale)


# -- train ---------------------------------------------------------------------------------------


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="learn to follow the line (Q-learning by default)",
                       description="Learn on the embedded simulator; writes a run folder.")
    add_track_options(p)
    from . import presets

    p.add_argument("--preset", default=None, metavar="NAME",
                   help="a named set of the options below; options given explicitly override "
                        "it. " + presets.describe())
    p.add_argument("--algo", default=None,
                   choices=["qlearning", "q-speed", "dqn", "double-dqn", "cem"],
                   help="learning algorithm (default: qlearning, the original's; q-speed: the "
                        "original's speed learner Speed_4, 30 line x speed states, 10 actions, "
                        "100-step episodes by default; cem: the racing driver of --preset race)")
    p.add_argument("--seed", type=argtypes.seed, default=0, help="random seed (default: 0)")
    p.add_argument("--seeds", default=None, metavar="1..K",
                   help="train several seeds at once (1..K, or a comma list such as 1,2,5): "
                        "runs DIR/seed<S>/ and DIR/summary.json, DIR from --out "
                        "(default: runs/<algo>-<track>-seeds)")
    p.add_argument("--jobs", type=argtypes.int_in(1, 1024), default=None, metavar="J",
                   help="with --seeds: processes training at the same time (default: CPUs)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run folder (default: runs/<algo>-<track>-seed<S>)")
    from .config import DQNConfig

    p.add_argument("--num-envs", type=argtypes.int_in(1, MAX_ROBOTS), default=None, metavar="N",
                   help="robots learning in parallel on one table (default: 1, the original; "
                        f"dqn: {DQNConfig().num_envs})")
    p.add_argument("--backend", choices=["numba", "numpy"], default=None,
                   help="simulator implementation (default: numba when installed)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    add_config_options(p, QLearningConfig)
    add_config_options(p, SpeedQConfig, prefix="q-speed-", skip=("max_steps",))
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="dqn: learning budget in environment steps (default: "
                        f"{DQNConfig().steps})")
    from .modes import OBS_MODES

    p.add_argument("--obs", choices=list(OBS_MODES), default=None,
                   help="dqn: network input, the last k camera rows, one row, or the line state "
                        "(default: rows)")
    add_config_options(p, DQNConfig, prefix="dqn-",
                       skip=("steps", "obs", "num_envs", "max_steps", "random_start", "double"))
    from .config import CEMConfig

    add_config_options(p, CEMConfig, prefix="cem-")
    add_sim_options(p)
    p.set_defaults(run=_run_train)


def _run_train(args) -> int:
    from . import presets

    presets.apply(args)
    args.algo = args.algo or "qlearning"
    if args.num_envs is None and args.algo not in ("dqn", "double-dqn"):
        args.num_envs = 1                            # the DQN's default is its config's
    _refuse_other_learners_options(args)
    if getattr(args, "seeds", None) is not None:
        return _run_seeds(args)
    if args.algo in ("dqn", "double-dqn"):
        return importlib.import_module(".dqn", __package__).run_train(args)
    if args.algo == "cem":
        return importlib.import_module(".cem", __package__).run_train(args)
    if args.algo not in TABULAR:
        raise LinefollowError(f"--algo {args.algo} is not in this build of linefollow")
    return _run_qlearning(args)


def _options_of_learners() -> dict[str, set[str]]:
    """algo -> the option destinations of ``train`` that it reads (besides track and sim)."""
    from .config import CEMConfig, DQNConfig

    names = lambda cls, prefix="": {prefix + f.name for f in dataclasses.fields(cls)}  # noqa: E731
    episode = {"max_steps", "random_start"}          # shared by the learners with episodes
    table = names(QLearningConfig) - episode
    dqn = names(DQNConfig, "dqn_") | {"steps", "obs"} | episode
    return {"qlearning": table | episode, "q-speed": table | episode | names(SpeedQConfig, "q_speed_"),
            "dqn": dqn, "double-dqn": dqn, "cem": names(CEMConfig, "cem_")}


def _refuse_other_learners_options(args) -> None:
    """``train --algo dqn --alpha 0.5`` is one error line, not a silently ignored option."""
    uses = _options_of_learners()
    every = set().union(*uses.values())
    given = sorted(d for d in every - uses.get(args.algo, every) if getattr(args, d, None) is not None)
    if given:
        opts = ", ".join("--" + d.replace("_", "-") for d in given)
        raise LinefollowError(f"{opts}: not an option of --algo {args.algo} (see linefollow "
                              "train --help for which learner reads which option)")


def _run_qlearning(args) -> int:
    """``linefollow train`` (--algo qlearning or q-speed): learn a Q-table, write the run folder."""
    from .metrics import TB_DIR, Metrics
    from .progress import Progress
    from .rundir import RunFolder
    from .training import train_qlearning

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
        from .agents import qspeed

        task = qspeed.task(speed_cfg, sim_cfg, track)
    out = args.out or Path("runs") / f"{args.algo}-{_safe(track.name)}-seed{args.seed}"
    bar = None if args.quiet else Progress(cfg.episodes, "train")
    recent: list = []

    rate_from: list = []   # (time, steps) at the first finished episode: set-up is not counted

    def on_episode(ep, res):
        recent.append(ep)
        del recent[:-100]
        if bar is not None:
            steps = sum(e.steps for e in recent) / len(recent)
            laps = max(e.laps for e in recent)
            bar.update(len(res.episodes),
                       f"eps {ep.epsilon:.3f} | last 100: steps/ep {steps:.0f}, most laps {laps}"
                       f" | {_rate(rate_from, res.steps)}", elapsed=res.wall_time_s,
                       mean_return=res.metrics.mean_return())

    config = {"algo": args.algo, "track": args.track, "scale": args.scale, "seed": args.seed,
              "num_envs": args.num_envs, "qlearning": dataclasses.asdict(cfg),
              **({"q_speed": dataclasses.asdict(speed_cfg)} if speed_cfg else {}),
              "sim": dataclasses.asdict(sim_cfg), "version": __version__}
    with RunFolder(out) as run:
        metrics = Metrics(run.path(TB_DIR), config)
        result = train_qlearning(track, cfg, sim_cfg, seed=args.seed, num_robots=args.num_envs,
                                 on_episode=on_episode, backend=args.backend, task=task,
                                 metrics=metrics)
        metrics.close()
        if bar is not None:
            bar.close()
        result.table.save(run.path("q_table.npy"))
        run.write_text("q_table.txt", result.table.to_text())
        run.write_text("episodes.csv", metrics.csv())
        records = {"track": track.name, "seed": args.seed, "algo": args.algo,
                   "num_envs": args.num_envs, **result.records()}
        run.write_json("records.json", records)
        run.write_json("config.json", config)
    note = " (interrupted: saved what was learned)" if result.interrupted else ""
    r = result.records()
    print(f"learned {r['episodes']} episodes, {r['steps']} steps ({r['simulated_time_s']:.0f} s "
          f"simulated) in {result.wall_time_s:.2f} s{note}")
    print(result.table.to_text(), end="")
    print(f"saved {out}/q_table.npy, q_table.txt, records.json, episodes.csv, config.json"
          + (f", {TB_DIR}/" if metrics.tensorboard else f"; {metrics.note}"))
    return 130 if result.interrupted else 0


def _speed_config(args) -> SpeedQConfig | None:
    """q-speed's settings (its episodes are 100 steps unless --max-steps says otherwise)."""
    if args.algo != "q-speed":
        return None
    from .agents import qspeed

    qspeed.check_options(args)
    return config_from_options(args, SpeedQConfig, "q-speed-")


def _rate(start: list, steps: int) -> str:
    """Steps per second since the first call (which only records its time and step count)."""
    import time

    now = time.perf_counter()
    if not start:
        start.extend((now, steps))
        return "- steps/s"
    return f"{(steps - start[1]) / max(now - start[0], 1e-9):.0f} steps/s"


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in name)


# -- train --seeds -------------------------------------------------------------------------------


def parse_seeds(text: str) -> list[int]:
    """``"1..4"`` -> [1, 2, 3, 4]; ``"1,2,5"``; both mixed (``"1..3,7"``)."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            if ".." in part:
                lo, hi = (int(v) for v in part.split(".."))
                if hi < lo:
                    raise ValueError
            elif part:
                lo = hi = int(part)
            else:
                continue
        except ValueError:
            raise LinefollowError(f"--seeds: {part!r} is not a seed or a range A..B") from None
        if lo < 0 or hi > MAX_SEED:
            raise LinefollowError(f"--seeds: each seed must be in [0, {MAX_SEED}]")
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise LinefollowError(f"--seeds lists more than {MAX_SEEDS:,} seeds")
        seeds.extend(range(lo, hi + 1))
    if not seeds:
        raise LinefollowError("--seeds needs at least one seed, each 0 or more")
    if len(set(seeds)) != len(seeds):
        raise LinefollowError("--seeds lists a seed twice")
    return seeds


def _train_one(args) -> tuple[int, int, str]:
    """One seed of ``train --seeds`` (in a worker process): (seed, exit code, its output)."""
    from .trials import train_trial

    return (args.seed, *train_trial(args))


def _run_seeds(args) -> int:
    import os
    import time

    seeds = parse_seeds(args.seeds)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    jobs = min(jobs, len(seeds))
    track = load_track_from(args)  # fail early on a bad track, before any process starts
    base = args.out or Path("runs") / f"{args.algo}-{_safe(track.name)}-seeds"
    runs = []
    for seed in seeds:
        one = argparse.Namespace(**vars(args))
        one.seeds, one.seed, one.quiet, one.out = None, seed, True, base / f"seed{seed}"
        runs.append(one)
    t0 = time.perf_counter()
    results: dict[int, tuple[int, str]] = {}

    def record(seed: int, rc: int | None, text: str) -> None:
        if rc is None:   # never started: the run was interrupted first
            return
        results[seed] = (rc, text)
        print(f"seed {seed}: " + (text.splitlines() or ["(no output)"])[0], flush=True)

    interrupted = False
    try:
        if jobs == 1:
            for one in runs:
                record(*_train_one(one))
                if results[one.seed][0] == 130:   # interrupted (and saved): no further seed
                    raise KeyboardInterrupt
        else:
            _train_in_pool(runs, jobs, record)
    except KeyboardInterrupt:   # Ctrl-C, SIGTERM, SIGHUP: the seeds begun are saved, no new one
        interrupted = True
    wall = time.perf_counter() - t0
    summary = {"algo": args.algo, "track": track.name, "seeds": seeds, "jobs": jobs,
               "wall_time_s": round(wall, 3), "interrupted": interrupted, "runs": []}
    for seed in seeds:
        rc, _ = results.get(seed, (None, ""))   # None: never started (interrupted before)
        rec_path = base / f"seed{seed}" / "records.json"
        rec = json.loads(rec_path.read_text()) if rc in (0, 130) and rec_path.is_file() else {}
        summary["runs"].append({"seed": seed, "exit": rc, "dir": str(base / f"seed{seed}"),
                                "records": rec})
    base.mkdir(parents=True, exist_ok=True)
    (base / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    ok = sum(results[s][0] == 0 for s in results)
    note = f" (interrupted: {len(seeds) - len(results)} not started)" if interrupted else ""
    print(f"trained {ok} of {len(seeds)} seeds in {wall:.2f} s ({jobs} processes){note}; "
          f"saved {base}/seed<S>/ and {base}/summary.json")
    if interrupted:
        raise KeyboardInterrupt   # main() reports it and exits 130 (or 128 + the signal)
    return 0 if ok == len(seeds) else max(results[s][0] for s in seeds)


_STOP_SEEDS = None   # in a --seeds worker: set by the main process when it is interrupted


def _seed_worker(stop) -> None:
    """A --seeds worker: the main process decides when to stop (``stop``, and one SIGTERM to
    each worker), so a terminal's Ctrl-C to the whole process group cannot interrupt a worker
    while it saves."""
    global _STOP_SEEDS
    _STOP_SEEDS = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _train_one_unless_stopped(args) -> tuple[int, int | None, str]:
    if _STOP_SEEDS is not None and _STOP_SEEDS.is_set():   # queued before the interrupt
        return args.seed, None, ""
    return _train_one(args)


def _train_in_pool(runs: list, jobs: int, record) -> None:
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    stop = ctx.Event()
    pool = cf.ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_seed_worker,
                                  initargs=(stop,))
    futures = [pool.submit(_train_one_unless_stopped, one) for one in runs]
    try:
        for fut in cf.as_completed(futures):
            record(*fut.result())
    except KeyboardInterrupt:
        stop.set()                            # seeds not begun are not begun
        for fut in futures:
            fut.cancel()
        for proc in list(getattr(pool, "_processes", {}).values()):
            if proc.is_alive():               # seeds training: stop and save (their SIGTERM
                os.kill(proc.pid, signal.SIGTERM)   # handler is cli.main's, inherited)
        for fut in futures:
            if not fut.cancelled():
                try:
                    record(*fut.result(timeout=120))
                except Exception:   # a worker that died: its seed has no result
                    pass
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


# -- drive ---------------------------------------------------------------------------------------


def _add_drive(sub) -> None:
    p = sub.add_parser("drive", help="drive the track with a learned or hand-written policy")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--q-table", type=Path, metavar="FILE", help="a q_table.npy from train")
    src.add_argument("--model", type=Path, metavar="FILE",
                     help="a model.pt from train --algo dqn, or a Stable-Baselines3 .zip (PPO, A2C, "
                          "DQN; SB3 zips hold pickles: load only your own)")
    src.add_argument("--policy", choices=["hand"], help="a built-in controller")
    p.add_argument("--hand-speeds", default="33.5,30.1,28.7,27.3,26.5", metavar="B,b,m,s,S",
                   help="hand controller wheel speeds biggest..smallest in rad/s "
                        "(default: the fastest recorded set)")
    add_track_options(p, default=None)
    p.add_argument("--laps", type=argtypes.int_in(1, MAX_LAPS), default=3,
                   help="laps to drive (default: 3)")
    p.add_argument("--max-time", type=argtypes.float_in(0.0, MAX_DRIVE_TIME_S, lo_open=True),
                   default=None, metavar="S",
                   help="simulated seconds allowed (default: each lap at half the base speed)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="also write drive.json and trajectory.csv into this folder")
    p.add_argument("--video", type=Path, default=None, metavar="FILE",
                   help="also write a video of the drive from above (.mp4: H.264 yuv420p, needs "
                        "the video extra; .gif), one frame per camera frame")
    add_sim_options(p)
    p.set_defaults(run=_run_drive)


def _trained_config(path: Path | None) -> dict:
    """The config.json that train wrote beside a Q-table or model ({} when there is none); one
    error line when it is there but unreadable (driving with other settings would be wrong)."""
    if path is None:
        return {}
    cfg = path.parent / "config.json"
    if not cfg.is_file():
        return {}
    try:
        data = json.loads(cfg.read_text())
    except (OSError, ValueError) as exc:
        raise LinefollowError(f"{cfg}: not a readable config.json ({exc}); it says how the policy "
                              "was trained: fix it, or move it away to use the defaults") from None
    if not isinstance(data, dict):
        raise LinefollowError(f"{cfg}: not a linefollow config.json (not an object)")
    return data


def trained_sim_config(args, trained: dict) -> SimConfig:
    """The options over the speed and camera the policy was trained with (its config.json)."""
    base = SimConfig()
    sim = trained.get("sim")
    if sim is not None:
        try:
            base = SimConfig(camera=CameraConfig(**sim["camera"]),
                             actions=ActionConfig(**sim["actions"]))
        except (TypeError, KeyError, AttributeError) as exc:   # an unknown or missing key
            raise LinefollowError(f"the config.json beside the policy has sim settings that are "
                                  f"not linefollow's ({exc})") from None
    return sim_config_from_options(args, base)


def _run_drive(args) -> int:
    from .agents.hand import HandController, HandSpeeds
    from .driving import HandPolicy, drive, model_policy, table_policy

    if args.video is not None:
        from .video import check_target

        check_target(args.video)           # before driving: a bad name costs nothing
    trained = _trained_config(args.q_table or args.model)
    sim_cfg = trained_sim_config(args, trained)
    if args.track is None and trained.get("track"):
        args.track, args.scale = trained["track"], args.scale or trained.get("scale")
    track = load_track_from(args)
    if args.q_table is not None:
        policy = table_policy(args.q_table, trained, sim_cfg)
    elif args.model is not None:
        policy = model_policy(args.model, sim_cfg)
    else:
        policy = HandPolicy(HandController(HandSpeeds.parse(args.hand_speeds)))
    traj: list = []
    rep = drive(track, policy, laps=args.laps, sim_cfg=sim_cfg, max_time_s=args.max_time,
                trajectory=traj)
    if args.out is not None:
        from .rundir import RunFolder

        with RunFolder(args.out, keep_others=True) as run:
            run.write_json("drive.json", rep.to_dict())
            lines = ["t,x,y,yaw,state"] + [f"{t:.4f},{x:.5f},{y:.5f},{yaw:.5f},{s}"
                                           for t, x, y, yaw, s in traj]
            run.write_text("trajectory.csv", "\n".join(lines) + "\n")
            run.write_json("drive_config.json", {"track": track.name, "policy": policy.name,
                                                 "sim": dataclasses.asdict(sim_cfg)})
    if args.video is not None:
        from .video import drive_video

        n = drive_video(args.video, track, sim_cfg, traj, f"{policy.name} on {track.name}")
        print(f"wrote {args.video}: {n} frames at {sim_cfg.camera.rate:g} frames/s",
              file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=2))
    else:
        print(rep.summary())
    return 0 if rep.laps_completed >= args.laps else 1


# -- perceive ------------------------------------------------------------------------------------


def _add_perceive(sub) -> None:
    p = sub.add_parser("perceive", help="print the line state of camera images (PNG/JPEG)")
    p.add_argument("files", nargs="+", type=Path, metavar="FILE")
    p.add_argument("--json", action="store_true", help="one JSON list of results")
    p.set_defaults(run=_run_perceive)


def _run_perceive(args) -> int:
    from . import perception
    from .imageio import read_image

    results, failed = [], 0
    for f in args.files:
        try:
            img = read_image(f)
            row = perception.middle_row(img)
            mask = perception.segment(row, channel_axis=row.ndim == 2)
            left, right = perception.edges(mask)
            state = int(perception.states_from_mask(mask))
        except LinefollowError as exc:
            print(f"linefollow perceive: error: {exc}", file=sys.stderr)
            failed += 1
            continue
        res = {"file": str(f), "state": state, "name": perception.STATE_NAMES[state],
               "left": int(left), "right": int(right), "width": int(mask.shape[-1]),
               "height": int(img.shape[0]) if img.ndim > 1 else 1}
        results.append(res)
        if not args.json:
            print(f"{f}: {state} {res['name']} (left {res['left']}, right {res['right']}, "
                  f"width {res['width']})")
    if args.json:
        print(json.dumps(results, indent=2))
    return 1 if failed else 0


# -- plot, tracks ----------------------------------------------------------------------------------


def _add_plot(sub) -> None:
    p = sub.add_parser("plot", help="write PNG plots of a run folder")
    p.add_argument("run_dir", type=Path, metavar="DIR")
    p.set_defaults(run=_run_plot)


def _run_plot(args) -> int:
    from .plotting import plot_run

    for path in plot_run(args.run_dir):
        print(f"wrote {path}")
    return 0


def _add_tracks(sub) -> None:
    p = sub.add_parser("tracks", help="list the built-in tracks, or draw one as PNG")
    p.add_argument("--png", type=Path, default=None, metavar="FILE",
                   help="draw --track as a map to this PNG: axes in metres, the line, its "
                        "direction, the start pose (needs the plot extra)")
    add_track_options(p)
    p.set_defaults(run=_run_tracks)


def _run_tracks(args) -> int:
    from .track import BUILTIN, load_track, track_names

    if args.png is not None:
        from .plotting import plot_track

        track = load_track_from(args)
        plot_track(track, args.png)
        print(f"wrote {args.png} ({track.describe()})")
        return 0
    for name in BUILTIN:
        print(load_track(name).describe())
    print("also: " + ", ".join(track_names()[len(BUILTIN):]))
    return 0


# -- entry point ---------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="linefollow", description="A 3pi robot learns to follow a line.")
    parser.add_argument("--version", action="version", version=f"linefollow {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    for add in (_add_train, _add_drive, _add_perceive, _add_plot, _add_tracks):
        add(sub)
    for name, (module, help_text) in _EXTRA.items():
        try:
            mod = importlib.import_module(module, __package__)
        except ModuleNotFoundError as exc:  # not written yet in this checkout
            if exc.name == __package__ + module:
                continue
            raise
        mod.add_parser(sub, name, help_text)
    return parser


# Signals that end a run like Ctrl-C (what `timeout`, `kill`, `docker stop`, Slurm and a dropped
# SSH session send): the learners catch the KeyboardInterrupt and save what they learned.
_STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _stop_like_ctrl_c(received: list) -> None:
    def handler(signum, frame):
        received.append(signum)
        if len(received) == 1:   # a second one must not interrupt the saving of the first
            raise KeyboardInterrupt

    for sig in _STOP_SIGNALS:
        if signal.getsignal(sig) is signal.SIG_DFL:   # an ignored signal (nohup) stays ignored
            signal.signal(sig, handler)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # a bad option (one line printed) or --help: its exit code
        return int(exc.code or 0)
    received: list = []
    if args.command != "ros":   # the ROS nodes handle their signals themselves (ros/rosutil.py)
        _stop_like_ctrl_c(received)
    try:
        rc = int(args.run(args) or 0)
    except LinefollowError as exc:
        print(f"linefollow {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"linefollow {args.command}: interrupted", file=sys.stderr)
        rc = 130
    except BrokenPipeError:  # the reader went away (e.g. `| head`): what was saved stays saved
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        print(f"linefollow {args.command}: error: {exc}", file=sys.stderr)
        return 2
    # 128 + the signal's number, as a shell reports a process that a signal ended.
    return 128 + received[0] if received and rc == 130 else rc


if __name__ == "__main__":
    sys.exit(main())
