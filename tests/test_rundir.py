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
    assert sorted(p.name for p in out.iterdir()) == [".linefollow.json", "config.json"]
    assert json.loads((out / "config.json").read_text()) == {"new": 1}


def test_a_drive_into_a_run_folder_keeps_the_training_files(tmp_path):
    out = tmp_path / "run"
    _write(out, **{"config.json": "{}", "q_table.npy": "table"})
    _write(out, keep_others=True, **{"drive.json": "{}"})
    assert sorted(p.name for p in out.iterdir()) == [".linefollow.json", "config.json",
                                                      "drive.json", "q_table.npy"]


def test_a_folder_that_is_not_a_run_is_never_replaced(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(LinefollowError, match="linefollow did not write"):
        RunFolder(tmp_path)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_second_writer_of_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    with RunFolder(out) as first:
        first.write_text("config.json", "{}")
        with pytest.raises(LinefollowError, match="being written by another run"):
            RunFolder(out)
    _write(out, **{"config.json": "{}"})   # free again once the first has committed


def test_a_run_leaves_nothing_beside_its_folder(tmp_path):
    out = tmp_path / "run"
    _write(out, **{"config.json": "{}"})
    with pytest.raises(RuntimeError):
        with RunFolder(out):
            raise RuntimeError("a failed run")
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_lock_taken_on_a_lock_file_its_holder_removed_is_taken_again(tmp_path, monkeypatch):
    """The last holder removes the lock file as it lets go. A run that had opened that file
    then locks a file no longer there, which guards nothing: it must look again and find the
    writer that has locked the new file since."""
    import fcntl

    from linefollow.records import rundir

    out = tmp_path / "run"
    path = tmp_path / ".run.lock"
    real, newer = fcntl.flock, []

    def flock(f, how):   # between our open and our lock: the holder lets go, another run locks
        if not newer:
            os.unlink(path)
            newer.append(open(path, "a+"))
            real(newer[0], fcntl.LOCK_EX | fcntl.LOCK_NB)
        real(f, how)

    monkeypatch.setattr(rundir.fcntl, "flock", flock)
    with pytest.raises(LinefollowError, match="being written by another run"):
        RunFolder(out)
    newer[0].close()


def test_a_full_disk_at_the_lock_leaves_no_lock_file_and_names_it(tmp_path, monkeypatch):
    """The lock file can be created on a full disk, but not written: the run is refused with
    one line naming it, and no empty ``.NAME.lock`` stays beside the folder."""
    import errno

    from linefollow.records import rundir

    class Full:   # the opened lock file, on a disk with no room for its text
        def __init__(self, f):
            self.f = f

        def __getattr__(self, name):
            return getattr(self.f, name)

        def flush(self):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        def close(self):   # its text still buffered: closing flushes, and fails too
            self.f.close()
            self.flush()

    real = rundir._locked
    monkeypatch.setattr(rundir, "_locked", lambda path, out: Full(real(path, out)))
    with pytest.raises(LinefollowError, match=f"cannot write {tmp_path / '.run.lock'}: No space"):
        RunFolder(tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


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


def _endless_train(out, started: str) -> subprocess.Popen:
    """A `train` of 10^8 episodes into ``out``, once its stderr has shown ``started``."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "linefollow", "train", "--episodes",
                             "100000000", "--out", str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals)
    deadline, line = time.time() + 120, ""
    while time.time() < deadline and started not in line:
        line = proc.stderr.readline()
    return proc


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_save_what_was_learned(tmp_path, sig, code):
    out = tmp_path / "run"
    # learning has started: a line of an episode (the heartbeat's lines before it: the set-up)
    proc = _endless_train(out, "eps ")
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


def test_a_folder_with_a_foreign_config_is_never_replaced(tmp_path):
    """A config.json of someone else's does not make a run folder: only our list does."""
    out = tmp_path / "thesis"
    (out / "src").mkdir(parents=True)
    for name, text in (("config.json", "{}"), ("thesis.tex", "x"), ("src/main.c", "y")):
        (out / name).write_text(text)
    proc = subprocess.run([sys.executable, "-m", "linefollow", "train", "--episodes", "2",
                           "--out", str(out), "--quiet"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "did not write" in proc.stderr
    assert sorted(p.name for p in out.rglob("*")) == ["config.json", "main.c", "src", "thesis.tex"]


def test_a_drive_into_notes_does_not_make_them_ours(tmp_path):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "notes.txt").write_text("mine")
    _write(notes, keep_others=True, **{"drive.json": "{}"})
    with pytest.raises(LinefollowError, match="did not write"):
        RunFolder(notes)                     # a later training run is refused
    with pytest.raises(LinefollowError, match="not written by linefollow"):
        _write(notes, keep_others=True, **{"notes.txt": "theirs"})
    assert (notes / "notes.txt").read_text() == "mine"
    _write(notes, keep_others=True, **{"drive.json": "again"})   # ours: replaced
    assert (notes / "drive.json").read_text() == "again"


def test_files_that_appear_during_a_run_are_kept_and_the_run_goes_beside(tmp_path, capsys):
    out = tmp_path / "run"
    _write(out, **{"config.json": "1"})
    with RunFolder(out) as run:
        run.write_text("config.json", "2")
        (out / "mine.txt").write_text("added meanwhile")
    assert (out / "mine.txt").read_text() == "added meanwhile"
    assert (out / "config.json").read_text() == "1"
    assert (tmp_path / "run-2" / "config.json").read_text() == "2"
    assert "saved in" in capsys.readouterr().err


def test_seeds_into_a_folder_being_written_are_refused(tmp_path, capsys):
    from linefollow.cli.app import main

    out = tmp_path / "D"
    with RunFolder(out, keep_others=True):   # another `train --seeds --out D` at work
        assert main(["train", "--seeds", "0..1", "--episodes", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "being written by another run" in err[0], err
    assert not (out / "seed0").exists()


def test_ctrl_c_twice_while_saving_still_saves(tmp_path):
    out = tmp_path / "run"
    # learning has started: a line of an episode ("train [" shows while kernels still compile,
    # and a Ctrl-C before the first episode leaves nothing to save)
    proc = _endless_train(out, "eps ")
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)        # whenever it lands, the save goes on
    proc.communicate(timeout=60)
    # 130, or -SIGINT when the second one came as Python was already exiting (its shutdown
    # gives SIGINT back its default action): what was learned is saved either way
    assert proc.returncode in (130, -signal.SIGINT)
    assert json.loads((out / "records.json").read_text())["interrupted"] is True


def test_a_second_ctrl_c_does_not_interrupt_the_save(capsys):
    """The first Ctrl-C stops learning, the second (while saving) only says so, a third quits."""
    from linefollow.common import signals

    saved = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signals.stop_like_ctrl_c()
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        os.kill(os.getpid(), signal.SIGINT)     # the save goes on
        time.sleep(0.05)
        assert "linefollow: still saving what was interrupted (Ctrl-C once more quits" in \
            capsys.readouterr().err
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        signals.RECEIVED.clear()


def test_replace_ours_removes_only_listed_entries_of_the_folder_itself(tmp_path):
    """``replace_ours`` (``train --seeds``) drops what an earlier run listed, never a file it
    did not write nor one outside the folder that an edited list names."""
    out = tmp_path / "run"
    _write(out, **{"config.json": "{}", "q_table.txt": "old"})
    (out / "notes.txt").write_text("mine")
    (tmp_path / "outside").write_text("keep")
    listed = json.loads((out / ".linefollow.json").read_text())
    listed["files"] += ["../outside"]
    (out / ".linefollow.json").write_text(json.dumps(listed))
    with RunFolder(out, keep_others=True, replace_ours=True) as run:
        run.write_text("summary.json", "{}")
    assert sorted(p.name for p in out.iterdir()) == [".linefollow.json", "notes.txt",
                                                      "summary.json"]
    assert (tmp_path / "outside").read_text() == "keep"
    assert json.loads((out / ".linefollow.json").read_text())["files"] == ["summary.json"]
