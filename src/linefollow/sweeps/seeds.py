"""``linefollow train --seeds 1..K``: one training per seed, in worker processes, and a summary.

Each seed is a trial (``trials.train_trial``): the same folder, bytes and output as
``linefollow train --seed S --out DIR/seedS``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import time
from pathlib import Path

from linefollow.options import load_track_from, parse_seeds, safe_name


def _train_one(args) -> tuple[int, int, str]:
    """One seed of ``train --seeds`` (in a worker process): (seed, exit code, its output)."""
    from linefollow.sweeps.trials import train_trial

    return (args.seed, *train_trial(args))


def _seed_runs(args, seeds: list[int], base: Path) -> list[argparse.Namespace]:
    """The options of each seed's training: ``args`` with its seed and folder."""
    runs = []
    for seed in seeds:
        one = argparse.Namespace(**vars(args))
        one.seeds, one.seed, one.quiet, one.out = None, seed, True, base / f"seed{seed}"
        runs.append(one)
    return runs


def _train_all(runs: list, jobs: int, record, results: dict, on_started=None) -> bool:
    """Train every run (in ``jobs`` processes); True when interrupted. ``on_started()`` once
    every worker process is there."""
    on_started = on_started or (lambda: None)
    try:
        if jobs == 1:
            on_started()
            for one in runs:
                record(*_train_one(one))
                if results[one.seed][0] == 130:   # interrupted (and saved): no further seed
                    raise KeyboardInterrupt
        else:
            _train_in_pool(runs, jobs, record, on_started)
    except KeyboardInterrupt:   # Ctrl-C, SIGTERM, SIGHUP: the seeds begun are saved, no new one
        return True
    return False


def run_seeds(args) -> int:
    seeds = parse_seeds(args.seeds)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    jobs = min(jobs, len(seeds))
    track = load_track_from(args)  # fail early on a bad track, before any process starts
    base = args.out or Path("runs") / f"{args.algo}-{safe_name(track.name)}-seeds"
    from linefollow.records.rundir import RunFolder

    # DIR is locked for the whole command (a second `--seeds --out DIR` is refused at once) and
    # its summary.json checked to be ours before any seed trains; at the end what an earlier run
    # left there goes (its other seeds, a single run's files), as a training run replaces its folder
    folder = RunFolder(base, keep_others=True, replace_ours=True)
    try:
        return _run_seeds(args, seeds, jobs, track, base, folder)
    finally:
        folder.abort()   # nothing after the commit; else what was staged goes


def _run_seeds(args, seeds, jobs, track, base: Path, folder) -> int:
    summary_path = folder.path("summary.json")
    t0 = time.perf_counter()
    results: dict[int, tuple[int, str]] = {}

    from linefollow.common.progress import Progress

    # its heartbeat thread starts once the workers are forked (_train_all's on_started)
    bar = Progress(len(seeds), f"train --seeds ({jobs} processes)", heartbeat=False)

    def record(seed: int, rc: int | None, text: str) -> None:
        if rc is None:   # never started: the run was interrupted first
            return
        results[seed] = (rc, text)
        bar.say(f"seed {seed}: " + (text.splitlines() or ["(no output)"])[0])
        bar.update(len(results), f"seed {seed} done")

    try:
        interrupted = _train_all(_seed_runs(args, seeds, base), jobs, record, results,
                                 bar.start_heartbeat)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    _write_summary(args, track, seeds, jobs, wall, interrupted, results, base, summary_path)
    for seed in seeds:
        if (base / f"seed{seed}").is_dir():
            folder.claim(f"seed{seed}")
    folder.commit()
    print(_done_line(seeds, results, interrupted, wall, jobs)
          + f"; saved {base}/seed<S>/ and {base}/summary.json")
    if interrupted:
        raise KeyboardInterrupt   # main() reports it and exits 130 (or 128 + the signal)
    ok = sum(results[s][0] == 0 for s in results)
    return 0 if ok == len(seeds) else max(results[s][0] for s in seeds)


def _done_line(seeds, results, interrupted: bool, wall: float, jobs: int) -> str:
    """What was trained: "trained 2 of 4 seeds ... (interrupted: 1 saved part-way, 1 not
    started)"; an interrupted seed (exit 130) saved what it had learned."""
    ok = sum(rc == 0 for rc, _ in results.values())
    cut = sum(rc == 130 for rc, _ in results.values())
    notes = [f"{cut} saved part-way"] if cut else []
    if interrupted:
        notes.append(f"{len(seeds) - len(results)} not started")
    note = f" ({'interrupted: ' if interrupted else ''}{', '.join(notes)})" if notes else ""
    return f"trained {ok} of {len(seeds)} seeds in {wall:.2f} s ({jobs} processes){note}"


def _write_summary(args, track, seeds, jobs, wall, interrupted, results, base: Path,
                   path: Path) -> None:
    """DIR/summary.json: each seed's exit code, folder and records."""
    summary = {"algo": args.algo, "track": track.name, "seeds": seeds, "jobs": jobs,
               "wall_time_s": round(wall, 3), "interrupted": interrupted, "runs": []}
    for seed in seeds:
        rc, _ = results.get(seed, (None, ""))   # None: never started (interrupted before)
        rec_path = base / f"seed{seed}" / "records.json"
        rec = json.loads(rec_path.read_text()) if rc in (0, 130) and rec_path.is_file() else {}
        summary["runs"].append({"seed": seed, "exit": rc, "dir": str(base / f"seed{seed}"),
                                "records": rec})
    path.write_text(json.dumps(summary, indent=2) + "\n")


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


def _train_in_pool(runs: list, jobs: int, record, on_started) -> None:
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    stop = ctx.Event()
    pool = cf.ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_seed_worker,
                                  initargs=(stop,))
    futures = [pool.submit(_train_one_unless_stopped, one) for one in runs]
    on_started()        # the first submit forked every worker (the pool makes no more)
    try:
        for fut in cf.as_completed(futures):
            record(*fut.result())
    except KeyboardInterrupt:
        stop.set()                            # seeds not begun are not begun
        for fut in futures:
            fut.cancel()
        _stop_workers(pool)
        for fut in futures:
            if not fut.cancelled():
                try:
                    record(*fut.result(timeout=120))
                except Exception:   # a worker that died: its seed has no result
                    pass
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _stop_workers(pool) -> None:
    """One SIGTERM to each worker still training: it stops and saves (its SIGTERM handler is
    cli.main's, inherited)."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        if proc.is_alive():
            os.kill(proc.pid, signal.SIGTERM)
