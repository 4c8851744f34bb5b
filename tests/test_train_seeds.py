"""``linefollow train --seeds``: several seeds at once, each the same run as ``--seed S``."""

import json
import signal
import subprocess
import sys
import time

import pytest

from linefollow import options
from linefollow.cli import app as cli
from linefollow.common.errors import LinefollowError

from .conftest import alive


@pytest.mark.parametrize("text, seeds", [("1..4", [1, 2, 3, 4]), ("1,2,5", [1, 2, 5]),
                                         ("0..2,7", [0, 1, 2, 7]), ("3", [3])])
def test_seed_lists(text, seeds):
    assert options.parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "3..1", "1,1", "-1", "1..x"])
def test_bad_seed_lists(text):
    with pytest.raises(LinefollowError):
        options.parse_seeds(text)


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_seeds_train_like_single_runs_and_write_a_summary(tmp_path, capsys, jobs):
    small = ["--episodes", "20", "--max-steps", "200"]
    assert cli.main(["train", "--seeds", "1..2", "--jobs", jobs, "--out", str(tmp_path / "many"),
                     *small]) == 0
    assert cli.main(["train", "--seed", "2", "--quiet", "--out", str(tmp_path / "one"), *small]) == 0
    many = (tmp_path / "many" / "seed2" / "q_table.npy").read_bytes()
    assert many == (tmp_path / "one" / "q_table.npy").read_bytes()
    summary = json.loads((tmp_path / "many" / "summary.json").read_text())
    assert summary["seeds"] == [1, 2] and [r["exit"] for r in summary["runs"]] == [0, 0]
    assert summary["runs"][0]["records"]["episodes"] == 20
    assert "trained 2 of 2 seeds" in capsys.readouterr().out


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def test_sigterm_to_several_seeds_saves_the_begun_ones_and_leaves_no_worker(tmp_path):
    base = tmp_path / "seeds"
    proc = subprocess.Popen([sys.executable, "-m", "linefollow", "train", "--seeds", "0..5",
                             "--jobs", "2", "--episodes", "100000000", "--out", str(base)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL))
    deadline = time.time() + 120
    # two seeds' stages (the summary's own stage beside DIR is there from the start)
    while time.time() < deadline and len(list(base.glob(".partial-seed*"))) < 2:
        time.sleep(0.2)
    time.sleep(3.0)                     # both workers are learning
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert proc.returncode == 143
    summary = json.loads((base / "summary.json").read_text())
    assert summary["interrupted"] is True
    begun = [r for r in summary["runs"] if r["exit"] is not None]
    assert 1 <= len(begun) <= 2 and all(r["exit"] == 130 for r in begun)
    assert all(r["records"]["interrupted"] for r in begun)
    assert [r["exit"] for r in summary["runs"][len(begun):]] == [None] * (6 - len(begun))
    time.sleep(1.0)
    assert workers and not [w for w in workers if alive(w)]


def test_seeds_replace_what_an_earlier_run_left_in_their_folder(tmp_path, capsys):
    """A seeds run replaces its folder's earlier run as a training run does (fewer seeds, a
    single run's files), and keeps what linefollow did not write."""
    small = ["--episodes", "3", "--max-steps", "100", "--jobs", "1", "--quiet"]
    base, single, notes = tmp_path / "seeds", tmp_path / "single", tmp_path / "notes"
    assert cli.main(["train", "--seeds", "1..3", "--out", str(base), *small]) == 0
    assert cli.main(["train", "--seeds", "1..2", "--out", str(base), *small]) == 0
    assert sorted(p.name for p in base.iterdir()) == [".linefollow.json", "seed1", "seed2",
                                                       "summary.json"]
    assert json.loads((base / ".linefollow.json").read_text())["files"] == [
        "seed1", "seed2", "summary.json"]
    assert cli.main(["train", "--out", str(single), *small[:-3]]) == 0
    assert cli.main(["train", "--seeds", "1", "--out", str(single), *small]) == 0
    assert sorted(p.name for p in single.iterdir()) == [".linefollow.json", "seed1",
                                                         "summary.json"]
    notes.mkdir()
    (notes / "notes.txt").write_text("mine")
    assert cli.main(["train", "--seeds", "1", "--out", str(notes), *small]) == 0
    assert cli.main(["train", "--seeds", "2", "--out", str(notes), *small]) == 0
    assert sorted(p.name for p in notes.iterdir()) == [".linefollow.json", "notes.txt", "seed2",
                                                        "summary.json"]
    assert (notes / "notes.txt").read_text() == "mine"


def test_the_last_line_of_interrupted_seeds_says_what_was_saved(tmp_path, capsys, monkeypatch):
    from linefollow.sweeps import seeds

    # the first seed is interrupted and saves what it learned: the others do not start
    monkeypatch.setattr(seeds, "_train_one", lambda args: (args.seed, 130, "interrupted"))
    assert cli.main(["train", "--seeds", "1..3", "--jobs", "1", "--episodes", "3",
                     "--out", str(tmp_path / "seeds")]) == 130
    out = capsys.readouterr().out
    assert "trained 0 of 3 seeds" in out and "(interrupted: 1 saved part-way, 2 not started)" in out
