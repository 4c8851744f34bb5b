"""The Ray Tune side of ``linefollow sweep``: the driver (Tuner, restore) and the trial runner.

Imported only once Ray is known to be installed (``sweep.need_ray``). Ray is kept quiet and in
DIR: no dashboard, no usage statistics, Tune's state in ``DIR/tune``, an embedded cluster's
session files in a temporary folder that is removed at the end.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import logging
import os
import secrets
import shutil
import signal
import socket
import tempfile
import time
from pathlib import Path

import ray
from ray import tune

from linefollow.records.rundir import RunFolder
from linefollow.sweeps import plan as plan_mod
from linefollow.sweeps import reaper
from linefollow.sweeps.plan import TABULAR
from linefollow.sweeps.trials import evaluate_trial, read_json, train_trial

# Ray reads these in the driver and in every worker (runtime_env passes them on).
# RAY_worker_niceness=0: workers run at the driver's priority (Ray's default adds 15, so under
# `nice` or beside other jobs they would get almost no CPU). TUNE_PRINT_ALL_TRIAL_ERRORS=0: no
# traceback per failed Tune trial (the sweep says what failed in one line; Tune keeps each
# traceback in DIR/tune/batch-*/error.txt).
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "TUNE_DISABLE_AUTO_CALLBACK_LOGGERS": "1",
           "RAY_CHDIR_TO_TRIAL_DIR": "0", "TUNE_RESULT_BUFFER_LENGTH": "1",
           "RAY_AIR_NEW_OUTPUT": "0", "RAY_DEDUP_LOGS": "0", "RAY_worker_niceness": "0",
           "TUNE_PRINT_ALL_TRIAL_ERRORS": "0"}
REPORT_EVERY_S = 1.0   # DQN trials: at most one Tune report per second while learning
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
DISK_FULL_MARK = "no space left for the trial folders"   # how the driver recognises DiskFull


class DiskFull(RuntimeError):
    """A trial could not write into DIR: the disk (or the user's quota) is full. Its folder is
    not written (``RunFolder`` drops what it staged), so a resumed sweep runs it again."""


# -- in the worker: one trial ------------------------------------------------------------------


def _event(root: Path, what: str, trial: str, node: str) -> None:
    """One line of DIR/events.log (O_APPEND: lines of concurrent workers do not mix)."""
    line = f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {what} {trial} node={node[:12]} pid={os.getpid()}\n"
    fd = os.open(root / "events.log", os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line.encode())
    finally:
        os.close(fd)


def _learning_reporter(name: str):
    """A DQN trial's per-episode hook: reports the mean laps of its last 10 episodes to Tune."""
    recent: list[int] = []
    last = [0.0]

    def report(log, result) -> None:
        recent.append(log.laps)
        del recent[:-10]
        now = time.perf_counter()
        if now - last[0] >= REPORT_EVERY_S:
            last[0] = now
            report.count += 1
            tune.report({"trial": name, "score": sum(recent) / len(recent),
                         "env_steps": int(result.steps), "final": False})
    report.count = 0
    return report


def run_trial(spec: dict, trial: dict, root: Path, learning_reports: bool) -> dict:
    """Train and evaluate one trial into DIR/trials/<trial>/ unless it is already complete."""
    folder = root / "trials" / trial["trial"]
    done = read_json(folder / "trial.json")
    if done:
        return {**done, "skipped": True}
    for stale in folder.glob(".partial-*"):   # left by a worker killed while writing
        shutil.rmtree(stale, ignore_errors=True)
    node = ray.get_runtime_context().get_node_id()
    _event(root, "start", trial["trial"], node)
    ns = plan_mod.trial_args(spec["base"], trial["overrides"], trial["seed"], trial["track"], folder)
    ns.report_episode = _learning_reporter(trial["trial"]) if learning_reports else None
    t0 = time.perf_counter()
    rc, text = train_trial(ns)
    t1 = time.perf_counter()
    if rc == 130:   # stopped while learning: not finished, run again on resume
        return {"trial": trial["trial"], "exit": rc, "skipped": False}
    drive = evaluate_trial(ns, folder, spec["eval_laps"]) if rc == 0 else {}
    t2 = time.perf_counter()
    records = read_json(folder / "records.json")
    info = {"trial": trial["trial"], "config": trial["config"], "seed": trial["seed"],
            "track": trial["track"], "exit": rc, "error": "" if rc == 0 else text.strip()[-500:],
            "node_id": node, "node_ip": ray.util.get_node_ip_address(),
            "host": socket.gethostname(), "pid": os.getpid(),
            "learning_time_s": records.get("learning_time_s"),
            "train_time_s": round(t1 - t0, 3), "eval_time_s": round(t2 - t1, 3),
            "trial_time_s": round(t2 - t0, 3), "finished_at": round(time.time(), 3),
            "learning_reports": getattr(ns.report_episode, "count", 0)}
    with RunFolder(folder, keep_others=True) as run:   # trial.json last: its presence marks a complete folder
        if drive:
            run.write_json("drive.json", drive)
        run.write_json("trial.json", info)
    _event(root, "done", trial["trial"], node)
    return {**info, "skipped": False, **{k: drive.get(k) for k in ("laps_completed", "line_lost")}}


def trainable(config: dict) -> None:
    """One Ray Tune trial: a batch of sweep trials, one Tune report after each."""
    root = Path(config["dir"])
    learning = config["learning_reports"]
    for trial in config["trials"]:
        try:
            info = run_trial(config["spec"], trial, root, learning)
        except OSError as exc:
            if exc.errno not in DISK_FULL:
                raise
            raise DiskFull(f"{DISK_FULL_MARK}: {exc.filename or root}: {exc.strerror}") from None
        laps = info.get("laps_completed")
        if laps is None:
            laps = read_json(root / "trials" / trial["trial"] / "drive.json").get("laps_completed", 0)
        tune.report({"trial": trial["trial"], "score": float(laps or 0), "final": True,
                     "env_steps": int(config["max_t"]), "skipped": bool(info.get("skipped")),
                     "trial_time_s": float(info.get("trial_time_s") or 0.0),
                     "node_id": info.get("node_id", "")})


def batch_trainable(config: dict) -> None:
    """Tune's entry point: the batch of sweep trials in ``config["batch"]``. A trial that Tune
    restores without its config (its state cut short by a full disk) runs nothing: the trial
    folders say what is left, and ``run_on_ray`` runs that afresh."""
    if "batch" in config:
        trainable(config["batch"])


class Progress(tune.Callback):
    """One readable line per finished trial (Tune's own table is switched off), and between
    them linefollow's progress line (trials done, time left; a heartbeat while trials run)."""

    def __init__(self, total: int):
        self.total = total
        self.seen: set[str] = set()
        self.run_time = 0.0
        self.bar = None

    def __getstate__(self):          # Tune saves its callbacks: the line's thread stays here
        return {**self.__dict__, "bar": None}

    def setup(self, **info):
        from linefollow.common.progress import Progress as Line

        self.bar = Line(self.total, "sweep")
        self.bar.update(len(self.seen), "trials running")

    def on_trial_result(self, iteration, trials, trial, result, **info):
        if not result.get("final") or result["trial"] in self.seen:
            return
        self.seen.add(result["trial"])
        self.run_time += 0.0 if result.get("skipped") else result.get("trial_time_s", 0.0)
        how = "already done" if result.get("skipped") else \
            f"{result.get('trial_time_s', 0.0):.2f} s on node {str(result.get('node_id'))[:8]}"
        line = f"[{len(self.seen)}/{self.total}] {result['trial']}: {result['score']:.0f} laps ({how})"
        if self.bar is None:
            print(line, flush=True)
            return
        self.bar.say(line)
        self.bar.update(len(self.seen), "trials done")

    def on_experiment_end(self, trials, **info):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


# -- in the driver --------------------------------------------------------------------------------


def _init(address: str | None, tmp: str) -> None:
    """Connect to a cluster, or start an embedded one; this process's Ray files (lock files,
    and an embedded cluster's session) go to the temp folder ``tmp``, which ``_session``
    removes (and this, when the start fails)."""
    os.environ.update(RAY_ENV)
    os.environ["RAY_TMPDIR"] = tmp            # else Ray leaves /tmp/_ray_lockfiles behind
    common = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR,
                  runtime_env={"env_vars": dict(RAY_ENV)})
    try:
        if address:
            _connect(address, common)
        else:
            # The embedded cluster's auth token lives in the temp folder, not in ~/.ray (Ray's
            # default).
            token = Path(tmp) / "auth_token"
            token.write_text(_token())
            token.chmod(0o600)
            os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
            _embed(tmp, common)
    except BaseException:
        ray.shutdown()   # what of the session did start
        _remove(Path(tmp))
        raise


def _embed(tmp: str, common: dict) -> None:
    """ray.init of an embedded cluster; one error line when it does not come up (on a
    machine too busy for it, Ray's own start-up times out)."""
    try:
        ray.init(num_cpus=os.cpu_count() or 1, _temp_dir=tmp, **common)
    except Exception as exc:   # Ray raises bare Exceptions here
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise plan_mod.LinefollowError(f"Ray could not start its embedded cluster: {first}") from None


def _connect(address: str, common: dict) -> None:
    """ray.init of the cluster at ``address``; one error line when it cannot be reached."""
    try:
        ray.init(address=address, **common)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise plan_mod.LinefollowError(f"--address {address}: {str(exc).splitlines()[0]}") from None


@functools.cache
def _token() -> str:
    """This process's auth token for the clusters it embeds: Ray reads the token once per
    process, so a second embedded cluster with a new token would refuse the driver."""
    return secrets.token_hex(32)


def _tuner(plan: dict, root: Path, slots: int, restore: bool):
    steps = plan["base"].get("steps") or 200_000
    spec = {"base": plan["base"], "eval_laps": plan["eval_laps"]}
    overrides = {c["index"]: c["overrides"] for c in plan["configs"]}
    learning = plan["algo"] not in TABULAR
    todo = {**plan, "trials": _unfinished(plan, root)}   # a new experiment: what is left
    param_space = {"batch": tune.grid_search(
        [{"dir": str(root), "spec": spec, "learning_reports": learning, "max_t": steps,
          "trials": [{**t, "overrides": overrides[t["config"]]} for t in b]}
         for b in plan_mod.batches(todo, slots)])}
    fn = tune.with_resources(batch_trainable, {"cpu": plan["cpus_per_trial"]})
    if restore:
        return tune.Tuner.restore(str(root / "tune"), trainable=fn, resume_errored=True)
    scheduler = None
    if plan["scheduler"] == "asha":
        from ray.tune.schedulers import ASHAScheduler

        scheduler = ASHAScheduler(time_attr="env_steps", max_t=steps, grace_period=max(1, steps // 8))
    return tune.Tuner(
        fn, param_space=param_space,
        tune_config=tune.TuneConfig(metric="score", mode="max", scheduler=scheduler,
                                    reuse_actors=True, trial_dirname_creator=_dirname),
        run_config=tune.RunConfig(name="tune", storage_path=str(root), verbose=0,
                                  failure_config=tune.FailureConfig(max_failures=2),
                                  callbacks=[Progress(len(plan["trials"]))]))


def _remove(folder: Path) -> None:
    """Remove the embedded cluster's temp folder; its last processes may still be writing."""
    for _ in range(20):
        shutil.rmtree(folder, ignore_errors=True)
        if not folder.exists():
            return
        time.sleep(0.25)


def _error_line(error) -> str:
    """A failed Tune trial's error in one line: the DiskFull line when it is one (Ray wraps it
    in a traceback), else the first line."""
    lines = str(error).splitlines() or [type(error).__name__]
    return next((ln.strip() for ln in lines if DISK_FULL_MARK in ln), lines[0])


def _dirname(trial) -> str:
    return f"batch-{trial.trial_id}"


def run_on_ray(plan: dict, root: Path, address: str | None, restore: bool) -> dict:
    """Run (or resume) the sweep's Tune experiment on one Ray session: timing figures."""
    if not _unfinished(plan, root):   # nothing left (Tune's restore of a finished run fails)
        return {"wall_time_s": 0.0, "cluster_cpus": 0.0, "nodes": 0, "slots": 1,
                "tune_trials": 0, "errors": []}
    with _session(address, root):
        stats = _experiment(plan, root, restore)
        if restore and not stats["errors"] and _unfinished(plan, root):
            # Tune's restore came back without some trials: run the rest in a new experiment
            _fresh_start(root)
            again = _experiment(plan, root, False)
            again["wall_time_s"] = round(again["wall_time_s"] + stats["wall_time_s"], 3)
            stats = again
        return stats


@contextlib.contextmanager
def _session(address: str | None, root: Path | None = None):
    """A Ray session (see ``_init``), shut down at the end, this process's environment and
    signal handlers as they were. With the sweep folder ``root``, a watcher (``reaper.watch``)
    kills what the embedded cluster leaves should this process be killed outright."""
    saved = {k: os.environ.get(k) for k in (*RAY_ENV, "RAY_AUTH_TOKEN_PATH", "RAY_TMPDIR")}
    handlers = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}
    tmp = tempfile.mkdtemp(prefix=reaper.TEMP_PREFIX)   # short: Ray's socket paths < 108 chars
    try:
        with reaper.watch(root, tmp):
            _init(address, tmp)
            _stop_tune_like_ctrl_c(handlers)
            _quiet_tune()
            try:
                yield
            finally:
                ray.shutdown()
                _remove(Path(tmp))
    finally:
        _remove(Path(tmp))   # (done already, unless the watcher or Ray failed to start)
        for sig, handler in handlers.items():
            if handler is not None:
                signal.signal(sig, handler)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _stop_tune_like_ctrl_c(before: dict) -> None:
    """``ray.init`` sets a SIGTERM handler of its own (the sweep exited 1, and Ray's C++
    handler printed a stack), and Tune ends a run cleanly, its state saved, on SIGINT only.
    So SIGTERM and SIGHUP go to the handler they had before (the CLI's notes the signal for
    the exit code, 143 or 129), then end Tune's run as a Ctrl-C would; outside Tune's run they
    interrupt as Ctrl-C does. An ignored one (nohup) stays ignored."""
    outside = signal.getsignal(signal.SIGINT)

    def forward(signum, frame):
        prev, first = before[signum], True
        if callable(prev):
            try:
                prev(signum, frame)
                first = False      # a later signal: the handler has dealt with it
            except KeyboardInterrupt:
                pass
        if not first:
            return
        if signal.getsignal(signal.SIGINT) is outside:   # not in Tune's run
            raise KeyboardInterrupt
        signal.raise_signal(signal.SIGINT)                # Tune's handler: it stops its run

    for sig, prev in before.items():
        if prev is not signal.SIG_IGN:
            signal.signal(sig, forward)


def _quiet_tune() -> None:
    """No log lines of Tune's own in the driver: a failed trial or a state file Tune could not
    save (a full disk) would each print a traceback; the sweep reports them in one line."""
    for name in ("ray.tune", "ray.train"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _restorable(state: Path) -> bool:
    """Whether Ray Tune can read back its state in DIR/tune. Tune writes its JSON files in
    place, so a full disk leaves them cut short (and Tune's restore then loses trials)."""
    pkl = state / "tuner.pkl"
    if not pkl.is_file() or pkl.stat().st_size == 0:
        return False
    try:
        for f in state.glob("experiment_state-*.json"):   # (basic-variant-state is a pickle)
            json.loads(f.read_text())
    except (OSError, ValueError):
        return False
    return True


def _fresh_start(root: Path) -> None:
    """Set unreadable Tune state aside (DIR/tune-unreadable): a new Tune experiment then runs
    the trials that have no trial.json; the trial folders, not Tune, say what is finished."""
    aside = root / "tune-unreadable"
    shutil.rmtree(aside, ignore_errors=True)
    os.replace(root / "tune", aside)
    print(f"Ray Tune's state in {root / 'tune'} is cut short (a full disk?); it is kept in "
          f"{aside}, and the unfinished trials run in a new Tune experiment", flush=True)


def _unfinished(plan: dict, root: Path) -> list[dict]:
    return [t for t in plan["trials"] if not read_json(root / "trials" / t["trial"] / "trial.json")]


def _experiment(plan: dict, root: Path, restore: bool) -> dict:
    """One Tune experiment over the unfinished trials, on the Ray session already started."""
    if restore and not _restorable(root / "tune"):
        _fresh_start(root)
        restore = False
    cpus = float(ray.cluster_resources().get("CPU", 1))
    nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive")]
    slots = max(1, int(cpus // plan["cpus_per_trial"]))
    tuner = _tuner(plan, root, slots, restore)
    t0 = time.perf_counter()
    try:
        grid = tuner.fit()
        errors, count = [_error_line(r.error) for r in grid if r.error is not None], len(grid)
    except Exception:   # Tune itself stumbled on a full disk (e.g. an empty error pickle)
        if not _disk_is_full(root):
            raise
        errors, count = [f"{DISK_FULL_MARK}: {root}"], 0
    return {"wall_time_s": round(time.perf_counter() - t0, 3), "cluster_cpus": cpus,
            "nodes": len(nodes), "slots": slots, "tune_trials": count, "errors": errors}


def _disk_is_full(root: Path) -> bool:
    """Whether less than 1 MiB is left for DIR (what Tune's own writes need)."""
    try:
        st = os.statvfs(root)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 1 << 20
