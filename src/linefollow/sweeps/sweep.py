"""``linefollow sweep``: many ``train`` runs (configurations x seeds x tracks) on Ray Tune.

Every trial is one ``train`` (the code path of ``linefollow train``, ``trials.train_trial``) plus
its evaluation drive on its track, and leaves a run folder ``DIR/trials/<trial>/``. Short
Q-learning trials are batched, several to one Ray Tune trial, so Ray's cost per Tune trial is
spread over them; a DQN trial is one Tune trial of its own that reports as it learns (ASHA).
A trial folder is complete once its ``trial.json`` exists: a resumed sweep skips those.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path

from linefollow.argtypes import float_in, int_in
from linefollow.argtypes import seed as seed_type
from linefollow.common.errors import LinefollowError
from linefollow.sweeps import plan as plan_mod

PLAN = "sweep.json"
EVENTS = "events.log"
INSTALL = "linefollow sweep needs Ray Tune: pip install -e '.[sweep]' (from the clone) or make test"
CONNECT_TIMEOUT_S = 3.0   # --address HOST:PORT: how long a TCP connect may take before Ray is asked


def add_parser(sub, name: str, help_text: str) -> None:
    train = plan_mod.train_parser()
    p = sub.add_parser(name, help=help_text, parents=[train], conflict_handler="resolve",
                       description="Train and evaluate every configuration of --grid/--sample "
                                   "on every seed and track, on Ray Tune; any train option "
                                   "applies to every trial.")
    g = p.add_argument_group("sweep")
    g.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2",
                   help="vary a train option over these values (repeatable; ';' separates "
                        "values that hold commas)")
    g.add_argument("--sample", action="append", default=[], metavar="NAME=DIST",
                   help="draw a train option: uniform:LO,HI, loguniform:LO,HI, randint:LO,HI "
                        "(inclusive) or choice:A,B,... (repeatable)")
    g.add_argument("--num-samples", type=int_in(1, 10**6), default=1, metavar="K",
                   help="draws of the --sample options per grid combination (default: 1)")
    g.add_argument("--sample-seed", type=seed_type, default=0, metavar="S",
                   help="seed of the --sample draws (default: 0)")
    g.add_argument("--seeds", default="0", metavar="A..B", help="training seeds (default: 0)")
    g.add_argument("--tracks", default="race_city", metavar="T,...",
                   help="tracks: names, random:SEED, random:A..B (default: race_city)")
    g.add_argument("--eval-laps", type=int_in(1, 10_000), default=3, metavar="N",
                   help="laps of each trial's evaluation drive (default: 3)")
    g.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="sweep folder (default: runs/sweep-<algo>)")
    g.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="continue the sweep in DIR (Ray Tune's restore); finished trials stay")
    g.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                   help="an existing Ray cluster (default: start an embedded one)")
    g.add_argument("--cpus-per-trial", type=float_in(0.01, 1024.0), default=1.0, metavar="C",
                   help="CPUs Ray reserves per Tune trial (default: 1)")
    g.add_argument("--batch", type=int_in(1, 10**6), default=None, metavar="N",
                   help="trials per Ray Tune trial (default: qlearning batches that shrink "
                        "towards the end, dqn 1)")
    g.add_argument("--scheduler", choices=["fifo", "asha"], default="fifo",
                   help="asha: stop bad DQN trials early (Ray Tune's ASHA; default: fifo)")
    p.set_defaults(run=run, track=None, seed=None, jobs=None)


# -- the plan ------------------------------------------------------------------------------------


def build_plan(args) -> dict:
    """Every configuration and trial of the sweep, checked; JSON (it is saved as sweep.json)."""
    from linefollow.options import parse_seeds, safe_name

    if args.track is not None or args.seed is not None or args.jobs is not None:
        raise LinefollowError("a sweep sets the track, seed and jobs itself: use --tracks, --seeds")
    for flag, v, lo in (("--num-samples", args.num_samples, 1), ("--eval-laps", args.eval_laps, 1),
                        ("--batch", args.batch, 1), ("--cpus-per-trial", args.cpus_per_trial, 0.01)):
        if v is not None and v < lo:
            raise LinefollowError(f"{flag} must be at least {lo}")
    parser = plan_mod.train_parser()
    base = {d: _jsonable(getattr(args, d, None)) for d in plan_mod.train_dests(parser)}
    algo = plan_mod.trial_args(base, {}, 0, "race_city", Path(".")).algo   # after --preset
    if args.scheduler == "asha" and algo in plan_mod.TABULAR:
        raise LinefollowError("--scheduler asha needs --algo dqn or double-dqn (Q-learning trials "
                              "report once, at their end)")
    grid = plan_mod.parse_grid(parser, args.grid)
    samples = plan_mod.parse_sample(parser, args.sample, {g[1] for g in grid})
    plan_mod.check_values(base, grid, samples)
    seeds = parse_seeds(args.seeds)
    tracks = plan_mod.parse_tracks(args.tracks, args.scale)
    import numpy as np

    configs = plan_mod.configurations(grid, samples, args.num_samples,
                                      np.random.default_rng(args.sample_seed))
    names = {dest: name for name, dest, *_ in [*grid, *samples]}
    out = {"algo": algo, "base": base, "seeds": seeds, "tracks": tracks,
           "eval_laps": args.eval_laps, "batch": args.batch, "scheduler": args.scheduler,
           "cpus_per_trial": args.cpus_per_trial, "configs": [], "trials": []}
    for c, overrides in enumerate(configs):
        params = {names[d]: v for d, v in overrides.items()}
        out["configs"].append({"index": c, "params": params, "overrides": overrides})
        for track in tracks:
            short = safe_name(Path(track).stem if track.endswith(".png") else track)
            for seed in seeds:
                trial = f"c{c:03d}-{short}-seed{seed}"
                ns = plan_mod.trial_args(base, overrides, seed, track, Path(trial))
                plan_mod.check_trial_config(ns, f"configuration {params}")
                out["trials"].append({"trial": trial, "config": c, "seed": seed, "track": track})
                if ns.algo != algo:   # a grid over --algo or --preset: no one learner
                    out["algo"] = "mixed"
    return out


def _jsonable(v):
    return str(v) if isinstance(v, Path) else v


def load_plan(folder: Path) -> dict:
    """DIR/sweep.json, checked key by key and value by value (``plan.check_plan``)."""
    path = folder / PLAN
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        raise LinefollowError(f"{folder} is not a sweep folder ({PLAN} missing or unreadable)") from None
    try:
        return plan_mod.check_plan(data)
    except LinefollowError as exc:
        raise LinefollowError(f"{path}: {exc}") from None
    except (TypeError, ValueError, AttributeError, KeyError) as exc:   # a value no check foresaw
        raise LinefollowError(f"{path}: not a sweep plan linefollow can run "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None


def check_address(address: str | None) -> None:
    """``--address HOST:PORT`` where nothing listens is one line, before anything is written
    (``ray.init`` would wait, then speak of auth tokens)."""
    if address is None or address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise LinefollowError(f"--address {address}: write auto or HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise LinefollowError(f"--address {address}: no Ray cluster at {address} "
                              f"({exc.strerror or exc})") from None


def _never_started(folder: Path) -> bool:
    """A sweep folder whose sweep never ran a trial nor started Tune (Ray failed to start):
    a new sweep may take it over."""
    trials = folder / "trials"
    return not (folder / "tune").exists() and not (folder / EVENTS).exists() \
        and not (trials.is_dir() and any(trials.iterdir()))


def _reap(folder: Path) -> None:
    """What a sweep killed outright left (``reaper.reap``); one line when one still runs."""
    from linefollow.sweeps import reaper

    try:
        killed = reaper.reap(folder)
    except reaper.SweepRunning as exc:
        raise LinefollowError(str(exc)) from None
    if killed:
        print(f"stopped {killed} processes of the Ray cluster a killed sweep left in {folder}",
              flush=True)


# -- entry ---------------------------------------------------------------------------------------


def need_ray() -> None:
    """Import Ray Tune, or say how to install it."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray.tune  # noqa: F401
    except ImportError:
        raise LinefollowError(INSTALL) from None


def _disk_full(folder: Path, n: int, why: str, finished: int | None = None) -> None:
    """One error line for a sweep that ran out of disk: what is kept and how to go on."""
    if finished is None:
        finished = sum((folder / "trials" / t["trial"] / "trial.json").exists()
                       for t in load_plan(folder)["trials"])
    raise LinefollowError(f"{folder}: {why}; {finished} of {n} trials finished and their "
                          f"folders are complete: free space, then linefollow sweep --resume {folder}")


def run(args) -> int:
    from linefollow.sweeps import summary as sweepsummary

    if args.resume is not None:
        folder = args.resume
        plan = load_plan(folder)
    else:
        plan = build_plan(args)
        folder = args.out or Path("runs") / f"sweep-{args.algo}"
        if (folder / PLAN).exists() and not _never_started(folder):
            raise LinefollowError(f"{folder} already holds a sweep: --resume {folder}, or another --out")
    if folder.is_dir():
        _reap(folder)   # first: whatever comes next, a killed sweep's processes are gone
    check_address(args.address)
    need_ray()
    from linefollow.sweeps import tune as sweepray

    if args.resume is None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / PLAN).write_text(json.dumps(plan, indent=2) + "\n")
    n = len(plan["trials"])
    print(f"sweep: {len(plan['configs'])} configurations x {len(plan['tracks'])} tracks x "
          f"{len(plan['seeds'])} seeds = {n} trials -> {folder}/trials/", flush=True)
    started = time.time()
    # a resumed sweep that never got as far as Tune's state runs its trials afresh
    restore = args.resume is not None and (folder / "tune").is_dir()
    stats = sweepray.run_on_ray(plan, folder.resolve(), args.address, restore)
    try:
        summary = sweepsummary.write(folder, plan, stats, started)
    except OSError as exc:
        if exc.errno not in sweepray.DISK_FULL:
            raise
        _disk_full(folder, n, exc.strerror)
    if any(sweepray.DISK_FULL_MARK in e for e in stats["errors"]):
        _disk_full(folder, n, "no space left on device", summary["finished"])
    sweepsummary.report(summary, folder)
    for err in stats["errors"][:3]:   # Tune trials that raised: their trials count as not run
        print(f"linefollow sweep: a Ray Tune trial failed: {err}", file=sys.stderr)
    if stats["errors"]:
        print(f"linefollow sweep: {len(stats['errors'])} Ray Tune trials failed; --resume {folder} "
              "runs them again", file=sys.stderr)
        return 1
    if summary["finished"] < n and plan["scheduler"] != "asha":
        print(f"sweep stopped with {summary['finished']} of {n} trials finished: resume with "
              f"linefollow sweep --resume {folder}", file=sys.stderr)
        return 130
    return 0 if summary["failed"] == 0 else 1
