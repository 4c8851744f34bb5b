"""The run-folder policy: one writer, staged outputs, whole-folder replacement, signals save."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from linefollow.common.errors import LinefollowError
from linefollow.records.rundir import RunFolder


def _write(out, keep_others=False, **files):
    with RunFolder(out, keep_others=keep_others) as run:
        for name, text in files.items():
            run.write_text(name, text)


def test_a_training_run_replaces_the_folder_whole(tmp_path):
    out = tmp_path / "run"
    _write(out, **{"config.json": "{}", "drive.json": "old"})
    _write(out, **{"config.json": "{\"new\": 1}"})
    assert sorted(p.name for p in out.iterdir()) == ["config.json"]
    assert json.loads((out / "config.json").read_text()) == {"new": 1}


def test_a_drive_into_a_run_folder_keeps_the_training_files(tmp_path):
    out = tmp_path / "run"
    _write(out, **{"config.json": "{}", "q_table.npy": "table"})
    _write(out, keep_others=True, **{"drive.json": "{}"})
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "drive.json", "q_table.npy"]


def test_a_folder_that_is_not_a_run_is_never_replaced(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(LinefollowError, match="not a linefollow run"):
        RunFolder(tmp_path)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_second_writer_of_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    with RunFolder(out) as first:
        first.write_text("config.json", "{}")
        with pytest.raises(LinefollowError, match="being written by another run"):
            RunFolder(out)
    _write(out, **{"config.json": "{}"})   # free again once the first has committed


def test_a_failed_run_leaves_the_earlier_one_and_no_stage(tmp_path):
    out = tmp_path / "run"
    _write(out, **{"config.json": "1"})
    with pytest.raises(RuntimeError):
        with RunFolder(out) as run:
            run.write_text("config.json", "2")
            raise RuntimeError("disk full")
    assert (out / "config.json").read_text() == "1"
    assert not list(tmp_path.glob(".partial-*"))


def test_what_a_killed_run_left_is_cleaned_and_reported(tmp_path, capsys):
    out = tmp_path / "run"
    _write(out, **{"config.json": "1"})
    (tmp_path / ".partial-run-killed").mkdir()
    (out / ".partial-old-style").mkdir()
    _write(out, **{"config.json": "2"})
    assert "removed 2 unfinished output folder(s)" in capsys.readouterr().err
    assert not list(tmp_path.glob(".partial-*")) and not list(out.glob(".partial-*"))


def test_a_run_killed_between_its_two_renames_is_restored(tmp_path, capsys):
    out = tmp_path / "run"
    _write(out, **{"config.json": "1"})
    aside = tmp_path / ".old-run-x"
    aside.mkdir()
    os.replace(out, aside / "run")          # the state a SIGKILL between the renames leaves
    RunFolder(out).abort()
    assert (out / "config.json").read_text() == "1"
    assert "restored" in capsys.readouterr().err


def test_the_run_folder_gets_the_usual_permissions(tmp_path):
    out = tmp_path / "run"
    _write(out, **{"config.json": "{}"})
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask


def _default_signals():
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_save_what_was_learned(tmp_path, sig, code):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "linefollow", "train", "--episodes",
                             "100000000", "--out", str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals)
    deadline, line = time.time() + 120, ""
    # learning has started: a line of an episode (the heartbeat's lines before it: the set-up)
    while time.time() < deadline and "eps " not in line:
        line = proc.stderr.readline()
    time.sleep(0.5)
    proc.send_signal(sig)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == code
    assert json.loads((out / "records.json").read_text())["interrupted"] is True
    assert np.any(np.load(out / "q_table.npy") != 0)
    assert not list(tmp_path.glob(".partial-*"))


def test_train_into_a_folder_being_written_is_one_error_line(tmp_path):
    out = tmp_path / "run"
    with RunFolder(out):
        proc = subprocess.run([sys.executable, "-m", "linefollow", "train", "--episodes", "5",
                               "--out", str(out), "--quiet"], capture_output=True, text=True,
                              timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "being written by another run" in proc.stderr
