"""``linefollow sweep``: the plan is checked before Ray starts; on a real two-node Ray cluster a
sweep runs trials on both nodes, each the same bytes as ``linefollow train``; an interrupted
sweep resumes without running a finished trial again."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from linefollow.cli import app as cli
from linefollow.sweeps import plan as sweepplan
from linefollow.sweeps import sweep

SMALL = ["--episodes", "30", "--max-steps", "300"]
LONGER = ["--episodes", "2000", "--max-steps", "300"]
# ~2 s a trial: a test that signals a sweep midway freezes it first (_signalled_midway), and the
# trials left must not all finish between the first one's end and that freeze
SLOW = ["--episodes", "30000", "--max-steps", "300"]


# -- the plan (no Ray) ---------------------------------------------------------------------------


@pytest.mark.parametrize("grid, message", [
    ("nope=1,2", "not a train option"),
    ("alpha=0.5,2", "--alpha 2.0 is outside [0.0, 1.0]"),
    ("alpha=", "the list of values is empty"),
    ("alpha=x", "not a valid value"),
    ("alpha=0.5,0.5", "listed twice"),
    ("seed=1,2", "set by the sweep itself"),
    ("backend=numba,fortran", "not one of"),
])
def test_a_bad_grid_is_one_error_line_before_anything_starts(tmp_path, capsys, grid, message):
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "--grid", grid, "--out", str(out), *SMALL]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["--sample", "alpha=normal:0,1"], "DIST one of"),
    (["--sample", "alpha=uniform:0.5"], "two bounds"),
    (["--sample", "episodes=uniform:1,5"], "randint for integers"),
    (["--sample", "alpha=randint:0,1"], "needs an integer option"),
    (["--sample", "alpha=loguniform:0,1"], "LO > 0"),
    (["--sample", "alpha=uniform:0.5,1.5"], "outside"),
    (["--tracks", "race_city,nowhere"], "unknown track"),
    (["--seeds", "3..1"], "--seeds"),
    (["--track", "race_city"], "use --tracks"),
    (["--scheduler", "asha"], "needs --algo dqn"),
])
def test_bad_sweep_options_are_one_error_line(tmp_path, capsys, argv, message):
    assert cli.main(["sweep", *argv, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "s").exists()


def _plan(argv):
    return sweep.build_plan(cli.build_parser().parse_args(["sweep", *argv]))


def test_plan_is_grid_times_tracks_times_seeds():
    plan = _plan(["--grid", "alpha=0.5,0.8", "--grid", "speed=15,20", "--seeds", "0..2",
                  "--tracks", "race_city,random:1..2"])
    assert [c["params"] for c in plan["configs"]] == [
        {"alpha": 0.5, "speed": 15.0}, {"alpha": 0.5, "speed": 20.0},
        {"alpha": 0.8, "speed": 15.0}, {"alpha": 0.8, "speed": 20.0}]
    assert plan["tracks"] == ["race_city", "random:1", "random:2"]
    assert len(plan["trials"]) == 4 * 3 * 3 == len({t["trial"] for t in plan["trials"]})
    assert plan["configs"][3]["overrides"] == {"alpha": 0.8, "speed": 20.0}


def test_a_huge_track_range_is_refused_before_it_is_listed():
    from linefollow.common.errors import LinefollowError
    with pytest.raises(LinefollowError, match="more than 10,000 tracks"):
        _plan(["--tracks", "race_city,random:0..1000000000000"])   # listed: no memory left
    assert len(_plan(["--tracks", "random:1..9999,race_city"])["tracks"]) == 10_000


def test_samples_are_drawn_from_their_seed_within_their_bounds():
    argv = ["--sample", "alpha=uniform:0.2,0.9", "--sample", "epsilon-decay=loguniform:1e-4,1e-2",
            "--sample", "max-steps=randint:100,200", "--sample", "backend=choice:numpy,numba",
            "--num-samples", "6"]
    one, again = _plan(argv), _plan(argv)
    other = _plan([*argv, "--sample-seed", "1"])
    params = [c["params"] for c in one["configs"]]
    assert params == [c["params"] for c in again["configs"]] != [c["params"] for c in other["configs"]]
    assert len(params) == 6
    assert all(0.2 <= p["alpha"] <= 0.9 and 1e-4 <= p["epsilon-decay"] <= 1e-2 for p in params)
    assert all(100 <= p["max-steps"] <= 200 and isinstance(p["max-steps"], int) for p in params)
    assert {p["backend"] for p in params} <= {"numpy", "numba"}


def test_batches_cut_qlearning_trials_and_keep_dqn_trials_alone():
    plan = _plan(["--seeds", "0..9"])
    assert [len(b) for b in sweepplan.batches(plan, slots=1)] == [4, 2, 2, 1, 1]
    assert sum(sweepplan.batches(plan, slots=2), []) == plan["trials"]
    many = _plan(["--seeds", "0..99"])   # big batches first, small ones last, all in order
    sizes = [len(b) for b in sweepplan.batches(many, slots=2)]
    assert sizes == sorted(sizes, reverse=True) and sizes[0] >= 4 * sizes[-1]
    assert sum(sweepplan.batches(many, slots=2), []) == many["trials"]
    fixed = _plan(["--seeds", "0..9", "--batch", "3"])
    assert [len(b) for b in sweepplan.batches(fixed, slots=2)] == [3, 3, 3, 1]
    dqn = _plan(["--seeds", "0..3", "--algo", "dqn"])
    assert [len(b) for b in sweepplan.batches(dqn, slots=1)] == [1, 1, 1, 1]


def test_train_options_pass_through_to_every_trial(tmp_path):
    plan = _plan(["--grid", "alpha=0.5", "--gamma", "0.9", "--episodes", "7", "--speed", "18"])
    ns = sweepplan.trial_args(plan["base"], plan["configs"][0]["overrides"], 3, "race_city",
                              tmp_path)
    assert (ns.alpha, ns.gamma, ns.episodes, ns.speed, ns.seed, ns.out) == \
        (0.5, 0.9, 7, 18.0, 3, tmp_path)


def test_resume_needs_a_sweep_folder(tmp_path, capsys):
    assert cli.main(["sweep", "--resume", str(tmp_path)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err


def _set(plan: dict, path: str, value) -> dict:
    """``plan`` with the entry at ``path`` ("trials.0.trial") set to ``value``, or removed
    (``value`` = ``_GONE``)."""
    *keys, last = [int(k) if k.isdigit() else k for k in path.split(".")]
    node = plan
    for k in keys:
        node = node[k]
    if value is _GONE:
        del node[last]
    else:
        node[last] = value
    return plan


_GONE = object()


@pytest.mark.parametrize("path, value, words", [
    ("trials", _GONE, "no 'trials'"),
    ("base", _GONE, "no 'base'"),
    ("trials", "c000", "'trials' is not a list"),
    ("eval_laps", 0, "eval_laps"),
    ("eval_laps", "3", "'eval_laps' is not a int"),
    ("scheduler", "hyperband", "scheduler"),
    ("cpus_per_trial", float("inf"), "cpus_per_trial"),
    ("seeds", ["0"], "seed"),
    ("base.episodes", "many", "episodes"),
    ("base.episodes", 2.5, "episodes"),
    ("base.gamma", 2.0, "gamma"),
    ("base.friction_circle", "yes", "friction_circle"),
    ("base.nosuch", 1, "not a train option"),
    ("configs.0.index", 7, "configuration 0"),
    ("configs.0.overrides", {"alpha": "high"}, "alpha"),
    ("trials.0.trial", "../../escape", "trial"),
    ("trials.0.config", 99, "trial"),
    ("trials.0.track", "elsewhere", "trial"),
    ("trials.1.trial", "c000-race_city-seed0", "twice"),
])
def test_resuming_a_plan_with_missing_keys_or_wrong_types_is_one_error_line(
        tmp_path, capsys, path, value, words):
    plan = json.loads(json.dumps(_plan(["--grid", "alpha=0.5,0.8", "--seeds", "0..1"])))
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "sweep.json").write_text(json.dumps(_set(plan, path, value)))
    # (a dead address: should a plan pass by mistake, the sweep stops there, not in Ray)
    assert cli.main(["sweep", "--resume", str(folder), "--address", _dead_address()]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err and "sweep.json" in err, err
    assert sorted(p.name for p in folder.iterdir()) == ["sweep.json"]


def test_a_plan_written_by_the_sweep_reads_back(tmp_path):
    for argv in (["--grid", "alpha=0.5,0.8"], ["--algo", "dqn", "--sample", "lr=loguniform:1e-4,1e-2"],
                 ["--grid", "preset=race,speed4"], ["--grid", "dqn-hidden=32,32;64", "--algo", "dqn"]):
        plan = _plan(argv)
        assert sweepplan.check_plan(json.loads(json.dumps(plan)))["trials"] == plan["trials"]


def _dead_address() -> str:
    from linefollow.sweeps.localray import free_port

    return f"127.0.0.1:{free_port()}"   # bound a moment ago, now closed: nothing listens


def test_an_address_where_nothing_listens_is_one_line_and_writes_nothing(tmp_path, capsys):
    address = _dead_address()
    out = tmp_path / "s"
    t0 = time.monotonic()
    assert cli.main(["sweep", "--address", address, "--out", str(out), *SMALL]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        f"linefollow sweep: error: --address {address}: no Ray cluster at {address} "
        "(Connection refused)"]
    assert time.monotonic() - t0 < sweep.CONNECT_TIMEOUT_S + 30   # (Ray's own wait: minutes)
    assert not out.exists()
    assert cli.main(["sweep", "--address", "nocolon", "--out", str(out), *SMALL]) == 2
    assert "write auto or HOST:PORT" in capsys.readouterr().err


def test_a_sweep_that_never_started_blocks_neither_a_new_one_nor_its_resume(tmp_path, capsys):
    """A folder whose sweep wrote its plan and never ran (Ray failed to start) is taken over
    by a new sweep, and --resume runs it from its plan (here both stop at the dead address,
    not at 'already holds a sweep' or 'no Ray Tune state')."""
    out = tmp_path / "s"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps(_plan(["--seeds", "0..1"])))
    address = _dead_address()
    for argv in (["--out", str(out), *SMALL], ["--resume", str(out)]):
        assert cli.main(["sweep", "--address", address, *argv]) == 2
        err = capsys.readouterr().err
        assert "no Ray cluster at" in err and len(err.strip().splitlines()) == 1, err
    (out / "trials" / "c000-race_city-seed0").mkdir(parents=True)   # this one did start
    assert cli.main(["sweep", "--address", address, "--out", str(out), *SMALL]) == 2
    assert "already holds a sweep" in capsys.readouterr().err


# -- a real two-node Ray cluster -------------------------------------------------------------------


def _wait_for(predicate, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


@pytest.fixture(scope="module")
def cluster():
    """A head and a second node, 1 CPU each, on free ports, each with its own temp dir, stopped
    by their process ids (linefollow.sweeps.localray)."""
    pytest.importorskip("ray.tune")
    from linefollow.sweeps.localray import local_cluster

    with local_cluster(nodes=2, cpus=1) as c:
        yield c


def _sweep(argv: list[str], env: dict, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "linefollow", "sweep", *argv], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


@pytest.mark.ray
@pytest.mark.slow
def test_sweep_on_two_nodes_gives_the_bytes_of_train(cluster, tmp_path):
    out = tmp_path / "sweep"
    # Trials of about 2 s (SLOW): Tune places the next trial while the first runs, so on the
    # second node. LONGER's trials (0.3-0.6 s) ended before Tune placed the next one, which
    # took the head node's free CPU: in two fresh clones' make test all of 8 and then of 16
    # trials ran there (summary.json: wall time about the sum of the trials' times).
    p = _sweep(["--grid", "alpha=0.5,0.8", "--seeds", "0..1", "--tracks", "race_city,random:3",
                "--batch", "1", "--address", cluster["address"], "--out", str(out), *SLOW],
               cluster["env"])
    text, _ = p.communicate(timeout=600)
    assert p.returncode == 0, text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["finished"] == summary["trials"] == 8
    rows = [r for c in summary["configs"] for r in c["trials"]]
    assert len({r["node_id"] for r in rows}) == 2, "trials ran on one node only"
    assert summary["ray"]["nodes"] == 2 and summary["best"] is not None
    assert (out / "summary.csv").read_text().count("\n") == 9 and (out / "summary.png").is_file()
    for c in summary["configs"]:
        assert c["seeds"] == [0, 1] and c["tracks"] == ["race_city", "random:3"]
        for r in c["trials"]:
            trial = Path(r["dir"])
            assert json.loads((trial / "drive.json").read_text())["laps_completed"] == r["laps"]
            alone = tmp_path / "alone" / r["trial"]
            assert cli.main(["train", "--quiet", "--alpha", str(c["params"]["alpha"]), "--seed",
                             str(r["seed"]), "--track", r["track"], "--out", str(alone), *SLOW]) == 0
            assert (trial / "q_table.npy").read_bytes() == (alone / "q_table.npy").read_bytes()
            assert (trial / "episodes.csv").read_bytes() == (alone / "episodes.csv").read_bytes()
    assert not any(out.glob("trials/*/.partial-*"))


def _done_lines(out: Path) -> list[str]:
    log = out / "events.log"
    return [ln.split()[2] for ln in log.read_text().splitlines() if ln.split()[1] == "done"] \
        if log.exists() else []


def _signalled_midway(p: subprocess.Popen, out: Path, sig: int, trials: int) -> None:
    """``sig`` to the sweep ``p`` once its first trial has finished. The sweep is frozen
    (SIGSTOP) before it is signalled, so that it cannot end first however slowly this test
    runs: while frozen it starts no trial, and its workers finish only those they have begun."""
    _wait_for(lambda: _done_lines(out) or p.poll() is not None, 300, "a first finished trial")
    p.send_signal(signal.SIGSTOP)
    assert p.poll() is None and len(_done_lines(out)) < trials, \
        "the sweep ended before it was signalled: its trials need more episodes (SLOW)"
    p.send_signal(sig)   # pending until the sweep runs on
    p.send_signal(signal.SIGCONT)


@pytest.mark.ray
@pytest.mark.slow
def test_an_interrupted_sweep_resumes_without_running_a_finished_trial_again(cluster, tmp_path):
    out = tmp_path / "sweep"
    argv = ["--seeds", "0..7", *SLOW, "--batch", "2", "--address", cluster["address"],
            "--out", str(out)]
    p = _sweep(argv, cluster["env"])
    try:
        _signalled_midway(p, out, signal.SIGINT, 8)   # Ctrl-C
        text, _ = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    before = _done_lines(out)
    assert p.returncode == 130, text
    assert "--resume" in text and 1 <= len(before) < 8
    for name in before:   # every finished trial's folder is complete
        folder = out / "trials" / name
        assert {"q_table.npy", "records.json", "drive.json", "trial.json"} <= \
            {f.name for f in folder.iterdir()}
    q = _sweep(["--resume", str(out), "--address", cluster["address"]], cluster["env"])
    text, _ = q.communicate(timeout=600)
    assert q.returncode == 0, text
    after = _done_lines(out)
    assert sorted(after) == sorted(set(after)) and len(after) == 8, "a trial ran twice"
    assert json.loads((out / "summary.json").read_text())["finished"] == 8
    assert not any(out.glob("trials/*/.partial-*"))
    first = np.load(out / "trials" / "c000-race_city-seed0" / "q_table.npy")
    assert first.shape[0] > 0


def _events(out: Path, what: str) -> list[list[str]]:
    """(time, what, trial, node=, pid=) of each events.log line about ``what``."""
    log = out / "events.log"
    lines = [ln.split() for ln in log.read_text().splitlines()] if log.exists() else []
    return [ln for ln in lines if ln[1] == what]


def _finished_at(out: Path) -> dict[str, float]:
    return {f.parent.name: json.loads(f.read_text())["finished_at"]
            for f in out.glob("trials/*/trial.json")}


@pytest.mark.ray
@pytest.mark.slow
def test_a_killed_worker_loses_no_finished_trial_and_the_sweep_resumes(cluster, tmp_path):
    out = tmp_path / "sweep"
    argv = ["--seeds", "0..9", "--batch", "5", "--address", cluster["address"], "--out", str(out),
            *LONGER]
    p = _sweep(argv, cluster["env"])
    try:
        _wait_for(lambda: _done_lines(out) or p.poll() is not None, 300, "a first finished trial")
        running = [ln for ln in _events(out, "start") if ln[2] not in _done_lines(out)]
        assert running, "no trial running to kill"
        pid = running[-1][4]
        before = _finished_at(out)
        os.kill(int(pid.split("=")[1]), signal.SIGKILL)   # that trial's Ray worker, by its pid
        text, _ = p.communicate(timeout=600)
    finally:
        if p.poll() is None:
            p.kill()
    ended = {ln[2] for ln in _events(out, "done") if ln[4] == pid}
    cut = [ln[2] for ln in _events(out, "start") if ln[4] == pid and ln[2] not in ended]
    assert len(cut) == 1, "the kill did not cut a trial off"
    victim = cut[0]
    # Tune retries the killed worker's batch (max_failures); --resume finishes what is left.
    q = _sweep(["--resume", str(out), "--address", cluster["address"]], cluster["env"])
    text2, _ = q.communicate(timeout=600)
    assert q.returncode == 0, text + text2
    done = _done_lines(out)
    assert sorted(done) == sorted(set(done)) and len(done) == 10, "a trial finished twice"
    assert victim in done and [ln[2] for ln in _events(out, "start")].count(victim) >= 2
    assert all(_finished_at(out)[name] == t for name, t in before.items()), "a finished trial ran again"
    assert json.loads((out / "summary.json").read_text())["finished"] == 10
    assert not any(out.glob("trials/.partial-*")) and not any(out.glob("trials/*/.partial-*"))


# A full disk for real, without root: a 16 MB tmpfs in a user and mount namespace of our own
# (`unshare -rm`), filled up by dd once the sweep's first trial is done; freed, then resumed.
FULL_DISK = r"""
set -u
mount -t tmpfs -o size=16m tmpfs "$MNT" || exit 97
"$PY" -m linefollow sweep --seeds 0..7 --batch 2 --episodes 300 --max-steps 300 --out "$MNT/s" \
    >"$RES/out1" 2>"$RES/err1" &
pid=$!
while kill -0 $pid 2>/dev/null && ! grep -qs " done " "$MNT/s/events.log"; do sleep 0.05; done
dd if=/dev/zero of="$MNT/ballast" bs=64k 2>/dev/null
wait $pid; echo $? >"$RES/rc1"
cp -a "$MNT/s" "$RES/full"
rm -f "$MNT/ballast"
"$PY" -m linefollow sweep --resume "$MNT/s" >"$RES/out2" 2>"$RES/err2"; echo $? >"$RES/rc2"
cp -a "$MNT/s" "$RES/resumed"
"""


def _can_mount_tmpfs() -> bool:
    if not shutil.which("unshare"):
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=1m tmpfs /mnt"],
                           capture_output=True, timeout=30)
    return probe.returncode == 0


@pytest.mark.ray
@pytest.mark.slow
def test_a_full_disk_keeps_finished_trials_and_the_sweep_resumes(tmp_path):
    pytest.importorskip("ray.tune")
    if not _can_mount_tmpfs():
        pytest.skip("no unprivileged user and mount namespaces here (unshare -rm)")
    res, mnt = tmp_path / "res", tmp_path / "mnt"
    res.mkdir()
    mnt.mkdir()
    env = {**os.environ, "PY": sys.executable, "MNT": str(mnt), "RES": str(res)}
    subprocess.run(["unshare", "-rm", "sh", "-c", FULL_DISK], env=env, timeout=900, check=True)
    err1 = (res / "err1").read_text()
    assert (res / "rc1").read_text().strip() == "2", (res / "out1").read_text() + err1
    # one error line; the other lines on stderr are the sweep's progress line (issue 28)
    errors = [ln for ln in err1.strip().splitlines() if not ln.startswith("sweep [")]
    assert len(errors) == 1 and errors[0].startswith("linefollow sweep: error:"), err1
    assert "no space left" in err1.lower() and "--resume" in err1 and "Traceback" not in err1
    full = res / "full"
    kept = [f.parent for f in full.glob("trials/*/trial.json")]
    assert 1 <= len(kept) < 8
    for folder in kept:   # every finished trial's folder is complete
        assert {"q_table.npy", "episodes.csv", "records.json", "drive.json"} <= \
            {f.name for f in folder.iterdir()}
    before = _finished_at(full)
    assert (res / "rc2").read_text().strip() == "0", (res / "out2").read_text() + \
        (res / "err2").read_text()
    resumed = res / "resumed"
    assert json.loads((resumed / "summary.json").read_text())["finished"] == 8
    assert all(_finished_at(resumed)[name] == t for name, t in before.items())
    done = _done_lines(resumed)   # (a "done" line may itself have met the full disk)
    assert sorted(done) == sorted(set(done)), "a trial finished twice"
    assert not any(resumed.glob("trials/.partial-*"))


def _descendants(pid: int) -> list[tuple[int, str]]:
    from linefollow.sweeps.reaper import descendants, start_time

    return [(p, start_time(p)) for p in descendants(pid)]


def _running(procs) -> list[int]:
    from linefollow.sweeps.reaper import start_time

    return [p for p, started in procs if started is not None and start_time(p) == started]


def _embedded_sweep_started(out: Path, argv: list[str]) -> subprocess.Popen:
    """A sweep on an embedded cluster, once its first trial has started."""
    p = _sweep([*argv, "--out", str(out)], {**os.environ}, start_new_session=True)
    _wait_for(lambda: _events(out, "start") or p.poll() is not None, 300, "a first trial")
    assert p.poll() is None, p.communicate()[0]
    return p


@pytest.mark.ray
@pytest.mark.slow
@pytest.mark.parametrize("watcher_too", [False, True])
def test_a_sweep_killed_outright_leaves_no_ray_process_nor_temp_folder(tmp_path, watcher_too):
    """SIGKILL of the driver: its watcher kills the cluster's processes (Ray's agents outlived
    it) and removes its temp folder; when the watcher is killed too, --resume reaps them, by
    their process ids and start times."""
    pytest.importorskip("ray.tune")
    from linefollow.sweeps import reaper

    out = tmp_path / "s"
    p = _embedded_sweep_started(out, ["--seeds", "0..3", "--batch", "2", *SLOW])
    _wait_for(lambda: len(json.loads((out / reaper.STATE).read_text())["procs"]) >= 4, 60,
              "the watcher noting the cluster")
    state = json.loads((out / reaper.STATE).read_text())
    procs = _descendants(p.pid)
    watcher = [q for q, _ in procs if b"linefollow.sweeps.reaper" in
               Path(f"/proc/{q}/cmdline").read_bytes()]
    assert len(watcher) == 1 and Path(state["tmp"]).is_dir()
    if watcher_too:
        os.kill(watcher[0], signal.SIGKILL)
        time.sleep(1.0)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=60)
    p.stdout.close()   # (what outlives the driver may hold the pipe)
    if not watcher_too:
        _wait_for(lambda: not _running(procs) and not Path(state["tmp"]).exists(), 60,
                  "the cluster to end with its driver")
        assert not (out / reaper.STATE).exists()
        return
    time.sleep(5.0)
    left = _running(procs)
    assert left, "nothing outlived the driver: this test no longer tests the reaping"
    # (a dead address: the reaping comes first, and no Ray need start on a busy machine)
    q = _sweep(["--resume", str(out), "--address", _dead_address()], {**os.environ})
    text, _ = q.communicate(timeout=600)
    assert q.returncode == 2 and "no Ray cluster at" in text, text
    assert f"stopped {len(left)} processes of the Ray cluster a killed sweep left" in text, \
        (text, [Path(f"/proc/{q}/cmdline").read_bytes()[:80] for q in left])
    assert not _running(procs) and not Path(state["tmp"]).exists()
    assert not (out / reaper.STATE).exists()


@pytest.mark.ray
@pytest.mark.slow
def test_a_sigterm_stops_the_sweep_like_ctrl_c_with_exit_143_and_one_line(tmp_path):
    pytest.importorskip("ray.tune")
    out = tmp_path / "s"
    p = _embedded_sweep_started(out, ["--seeds", "0..7", "--batch", "2", *SLOW])
    _signalled_midway(p, out, signal.SIGTERM, 8)
    text, _ = p.communicate(timeout=300)
    assert p.returncode == 143, text
    lines = [ln for ln in text.strip().splitlines() if "linefollow" in ln or "rror" in ln
             or "SIGTERM" in ln or "Traceback" in ln]
    assert lines == [f"sweep stopped with {len(_done_lines(out))} of 8 trials finished: resume "
                     f"with linefollow sweep --resume {out}"], text
    q = _sweep(["--resume", str(out)], {**os.environ})
    text, _ = q.communicate(timeout=600)
    assert q.returncode == 0, text
    assert json.loads((out / "summary.json").read_text())["finished"] == 8


FULL_TRAIN = r"""
set -u
mount -t tmpfs -o size=$SIZE tmpfs "$MNT" || exit 97
"$PY" -m linefollow train $ARGS --out "$MNT/run" >"$RES/out" 2>"$RES/err"; echo $? >"$RES/rc"
"""


@pytest.mark.slow
@pytest.mark.parametrize("size, args", [
    ("24k", "--episodes 2000 --max-steps 300"),   # Q-learning: its TensorBoard events, its table
    ("24k", "--algo dqn --steps 6000 --obs state --dqn-learning-starts 200 --max-steps 200"),
])
def test_train_on_a_full_disk_is_one_error_line(tmp_path, size, args):
    """No traceback from any thread (TensorBoard's writer once printed one), none from
    torch's zip writer (a DQN's model.pt): one line, exit 2."""
    if not _can_mount_tmpfs():
        pytest.skip("no unprivileged user and mount namespaces here (unshare -rm)")
    if "dqn" in args:
        pytest.importorskip("torch")
    res, mnt = tmp_path / "res", tmp_path / "mnt"
    res.mkdir()
    mnt.mkdir()
    env = {**os.environ, "PY": sys.executable, "MNT": str(mnt), "RES": str(res), "SIZE": size,
           "ARGS": args + " --quiet"}
    subprocess.run(["unshare", "-rm", "sh", "-c", FULL_TRAIN], env=env, timeout=600, check=True)
    err = (res / "err").read_text()
    assert (res / "rc").read_text().strip() == "2", err
    assert err.strip().splitlines() == ["linefollow train: error: [Errno 28] No space left on device"], err


@pytest.mark.ray
@pytest.mark.slow
def test_dqn_trials_report_as_they_learn_under_asha(cluster, tmp_path):
    pytest.importorskip("torch")
    out = tmp_path / "sweep"
    p = _sweep(["--algo", "dqn", "--steps", "3000", "--dqn-learning-starts", "200", "--obs", "state",
                "--max-steps", "400", "--seeds", "0..2", "--eval-laps", "1", "--scheduler", "asha",
                "--address", cluster["address"], "--out", str(out)], cluster["env"])
    text, _ = p.communicate(timeout=600)
    assert p.returncode == 0, text
    rows = [r for c in json.loads((out / "summary.json").read_text())["configs"] for r in c["trials"]]
    finished = [r for r in rows if r["status"] == "finished"]
    assert finished and all(r["status"] in ("finished", "not run") for r in rows)
    for r in finished:
        assert (Path(r["dir"]) / "model.pt").is_file()
        assert json.loads((Path(r["dir"]) / "trial.json").read_text())["learning_reports"] >= 1


def test_without_ray_the_error_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)   # import ray -> ImportError
    monkeypatch.setitem(sys.modules, "ray.tune", None)
    assert cli.main(["sweep", "--out", str(tmp_path / "s"), *SMALL]) == 2
    err = capsys.readouterr().err
    assert "pip install -e '.[sweep]'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()


def test_a_trial_restored_without_its_config_runs_nothing(monkeypatch):
    """After a full disk Tune can restore a trial without its config: it must not fail the
    resume (KeyError 'batch'); run_on_ray then runs what the trial folders say is left."""
    sweepray = pytest.importorskip("linefollow.sweeps.tune")
    ran = []
    monkeypatch.setattr(sweepray, "trainable", ran.append)
    assert sweepray.batch_trainable({}) is None and ran == []
    sweepray.batch_trainable({"batch": {"trials": []}})
    assert ran == [{"trials": []}]


def test_a_restore_that_left_trials_behind_runs_them_afresh(monkeypatch, tmp_path):
    sweepray = pytest.importorskip("linefollow.sweeps.tune")
    calls, left = [], [["t1"], ["t1"], []]   # unfinished: at the start, after the restore, at the end
    stats = {"wall_time_s": 1.0, "cluster_cpus": 2.0, "nodes": 1, "slots": 2, "tune_trials": 1,
             "errors": []}

    @contextlib.contextmanager
    def fake_session(address, root=None):
        calls.append("session")
        yield

    def fake_experiment(plan, root, restore):
        calls.append(restore)
        return dict(stats)

    monkeypatch.setattr(sweepray, "_session", fake_session)
    monkeypatch.setattr(sweepray, "_experiment", fake_experiment)
    monkeypatch.setattr(sweepray, "_unfinished", lambda plan, root: left.pop(0))
    monkeypatch.setattr(sweepray, "_fresh_start", lambda root: calls.append("aside"))
    out = sweepray.run_on_ray({}, tmp_path, None, True)
    assert calls == ["session", True, "aside", False] and out["wall_time_s"] == 2.0


TWO_SESSIONS = """
import os, ray
from linefollow.sweeps import tune as sweepray
for _ in range(2):
    with sweepray._session(None):
        tmp = os.environ["RAY_TMPDIR"]
        print(ray.cluster_resources()["CPU"])
    assert not os.path.exists(tmp) and "RAY_TMPDIR" not in os.environ
"""


@pytest.mark.ray
@pytest.mark.slow
def test_one_process_can_embed_a_cluster_twice(tmp_path):
    """A resume whose restore left trials behind once started a second embedded cluster in the
    same process with a new auth token, which Ray (reading the token once) refused."""
    pytest.importorskip("ray.tune")
    env = {k: v for k, v in os.environ.items() if k != "RAY_TMPDIR"}
    p = subprocess.run([sys.executable, "-c", TWO_SESSIONS], capture_output=True, text=True,
                       cwd=tmp_path, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert len(p.stdout.split()) == 2


@pytest.mark.parametrize("address", [None, "127.0.0.1:1"])
def test_a_failed_ray_start_leaves_no_temp_folder(monkeypatch, tmp_path, address):
    sweepray = pytest.importorskip("linefollow.sweeps.tune")
    made = []

    def mkdtemp(prefix):
        made.append(tmp_path / f"{prefix}x")
        made[-1].mkdir()
        return str(made[-1])

    def refuse(**kwargs):
        raise RuntimeError("refused")

    monkeypatch.setattr(sweepray.tempfile, "mkdtemp", mkdtemp)
    monkeypatch.setattr(sweepray.ray, "init", refuse)
    saved = dict(os.environ)
    with pytest.raises((RuntimeError, sweepray.plan_mod.LinefollowError)):
        with sweepray._session(address):
            pass
    assert made and not made[0].exists()
    assert dict(os.environ) == saved


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_reach_tune_as_a_ctrl_c_and_the_cli_as_themselves(sig):
    """ray.init replaces SIGTERM's handler; the session puts back one that tells the CLI's
    handler (the exit code: 128 + the signal) and then stops Tune's run as SIGINT does."""
    sweepray = pytest.importorskip("linefollow.sweeps.tune")
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, *sweepray.STOP_SIGNALS)}
    cli_saw, tune_saw = [], []

    def cli_handler(signum, frame):
        cli_saw.append(signum)
        if len(cli_saw) == 1:
            raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGINT, lambda s, f: None)       # outside Tune's run
        sweepray._stop_tune_like_ctrl_c({s: cli_handler for s in sweepray.STOP_SIGNALS})
        signal.signal(signal.SIGINT, lambda s, f: tune_saw.append(s))   # Tune's, in its run
        signal.raise_signal(sig)
        assert cli_saw == [sig] and tune_saw == [signal.SIGINT]
        signal.raise_signal(sig)                              # a second one: the CLI's alone
        assert cli_saw == [sig, sig] and tune_saw == [signal.SIGINT]
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
