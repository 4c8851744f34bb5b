import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from linefollow.cli.app import main
from linefollow.ros.harness import default_sigint  # stdlib only: no ROS needed


def run_cli(*args, cwd=None, timeout=300):
    """The real console entry point in a fresh process, as a user runs it."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "linefollow", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def assert_one_line_error(proc):
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "error" in lines[0]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    proc = run_cli("train", "--episodes", 2000, "--seed", 0, "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out


def test_train_writes_the_run_folder(run_dir):
    for name in ("q_table.npy", "q_table.txt", "records.json", "episodes.csv", "config.json"):
        assert (run_dir / name).is_file(), name
    rec = json.loads((run_dir / "records.json").read_text())
    assert rec["episodes"] == 2000 and rec["steps"] > 100000
    from linefollow.config import PhysicsConfig  # 0.6 m/s at the wheels, less the calibrated slip
    assert rec["mean_speed_m_per_s"] == pytest.approx(0.6 * (1 - PhysicsConfig().wheel_slip), abs=0.01)
    assert rec["distance_m"] > 1000 and rec["simulated_time_s"] > 1000
    q = np.load(run_dir / "q_table.npy")
    rows = (run_dir / "q_table.txt").read_text().splitlines()[1:9]
    assert [r.split()[0] for r in rows] == [str(s) for s in range(8)]
    for s, row in enumerate(rows[:7]):   # '*' marks each state's greedy action (not for "lost")
        cells = row.split()[-7:]
        assert [i for i, c in enumerate(cells) if c.endswith("*")] == [int(np.argmax(q[s]))]
    assert len((run_dir / "episodes.csv").read_text().splitlines()) == 2001
    assert not list(run_dir.glob(".partial-*"))


def test_drive_reports_laps_as_json(run_dir, capsys):
    assert main(["drive", "--q-table", str(run_dir / "q_table.npy"), "--laps", "3", "--json",
                 "--out", str(run_dir)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["laps_completed"] == 3 and rep["line_lost"] == 0
    assert len(rep["lap_times_s"]) == 3 and rep["rms_cross_track_mm"] > 0
    assert (run_dir / "trajectory.csv").is_file()


def test_plot_writes_the_three_pictures(run_dir, capsys):
    main(["drive", "--q-table", str(run_dir / "q_table.npy"), "--laps", "1", "--out", str(run_dir)])
    assert main(["plot", str(run_dir)]) == 0
    for name in ("learning_curve.png", "q_table.png", "trajectory.png"):
        data = (run_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10000


def test_same_seed_same_bytes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert main(["train", "--episodes", "300", "--seed", "7", "--out", str(out), "--quiet"]) == 0
    assert (a / "q_table.npy").read_bytes() == (b / "q_table.npy").read_bytes()
    assert (a / "episodes.csv").read_bytes() == (b / "episodes.csv").read_bytes()


def test_hand_policy_with_settable_speeds(capsys):
    assert main(["drive", "--policy", "hand", "--hand-speeds", "25,22.6,21.6,20.6,20",
                 "--laps", "1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["laps_completed"] == 1 and rep["policy"] == "hand"


def test_bad_inputs_give_one_error_line(tmp_path):
    np.save(tmp_path / "wrong.npy", np.zeros((3, 3)))
    (tmp_path / "corrupt.npy").write_bytes(b"not numpy")
    (tmp_path / "bad.png").write_bytes(b"not a png")
    cases = [
        ("drive", "--q-table", tmp_path / "missing.npy"),
        ("drive", "--q-table", tmp_path / "corrupt.npy"),
        ("drive", "--q-table", tmp_path / "wrong.npy"),
        ("drive", "--policy", "hand", "--track", "atlantis"),
        ("drive", "--policy", "hand", "--hand-speeds", "1,2"),
        ("perceive", tmp_path / "bad.png"),
        ("train", "--alpha", "1.5", "--out", tmp_path / "x"),
        ("train", "--episodes", "lots"),
        ("train", "--bogus"),
        ("drive", "--policy", "hand", "--laps", "0"),
    ]
    for args in cases:
        assert_one_line_error(run_cli(*args))


@pytest.mark.parametrize("args, message", [
    (["train", "--algo", "ppo", "--actions", "wheels-normalised", "--ppo-anneal-from", "1.5"],
     "error: --ppo-anneal-from 1.5 is outside [0.0, 0.99]"),
    (["train", "--alpha", "2"], "error: --alpha 2.0 is outside [0.0, 1.0]"),
    (["train", "--preset", "race-ppo-circle", "--steps", "0"], "error: --steps 0 is outside"),
    (["train", "--algo", "dqn", "--steps", "0"], "error: --steps 0 is outside"),
    (["drive", "--policy", "pid", "--camera-width", "0"], "error: --camera-width 0 is outside"),
    (["drive", "--policy", "pid", "--camera-renderer", "foo"],
     "error: --camera-renderer 'foo': choose texture, analytic"),
])
def test_a_value_out_of_range_is_named_as_the_option_typed(tmp_path, capsys, args, message):
    """The config names its field (``gamma``); the error names the option (``--ppo-gamma``)."""
    assert main([*args, "--out", str(tmp_path / "run")] if args[0] == "train" else args) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_a_failed_run_overwrites_nothing(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--episodes", "50", "--out", str(out), "--quiet"]) == 0
    before = (out / "q_table.npy").read_bytes()
    proc = run_cli("train", "--episodes", "50", "--track", "nowhere", "--out", out)
    assert_one_line_error(proc)
    assert (out / "q_table.npy").read_bytes() == before
    assert not list(tmp_path.glob(".partial-*")) and not list(out.glob(".partial-*"))


def test_ctrl_c_saves_what_was_learned(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "linefollow", "train", "--episodes",
                             "100000000", "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    # wait until learning has started (the first progress line of an episode: the heartbeat's
    # lines before it show the set-up), then interrupt
    deadline = time.time() + 120
    line = ""
    while time.time() < deadline and "eps " not in line:
        line = proc.stderr.readline()
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130
    rec = json.loads((out / "records.json").read_text())
    assert rec["interrupted"] is True and rec["episodes"] > 0
    q = np.load(out / "q_table.npy")
    assert q.shape == (8, 7) and np.any(q != 0)
    assert "interrupted" in stdout


def test_perceive_prints_states(tmp_path, capsys):
    from PIL import Image

    row = np.full((1, 50), 74, np.uint8)
    row[0, 20:31] = 0
    Image.fromarray(row).save(tmp_path / "row.png")
    rgb = np.zeros((480, 640, 3), np.uint8) + 74
    rgb[:, 630:640] = 0
    Image.fromarray(rgb).save(tmp_path / "big.png")
    assert main(["perceive", str(tmp_path / "row.png"), str(tmp_path / "big.png"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [r["state"] for r in res] == [3, 6]
    assert res[1]["width"] == 640


def test_tracks_lists_and_draws(tmp_path, capsys):
    assert main(["tracks"]) == 0
    assert "race_city_inner" in capsys.readouterr().out
    assert main(["tracks", "--track", "random:1", "--png", str(tmp_path / "t.png")]) == 0
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"


def test_a_closed_pipe_is_not_an_error(tmp_path):
    """`linefollow train ... | head -n 1`: the run is saved and nothing is printed to stderr."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "linefollow", "train", "--episodes", "50",
                             "--out", str(out), "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and err == ""
    assert (out / "q_table.npy").is_file()
