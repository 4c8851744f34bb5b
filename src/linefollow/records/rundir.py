"""Run folders: every output of a run is staged, then moved into place only when the run ends.

The policy every command that writes a run follows:

- The destination is checked before any work (``RunFolder(out)`` raises at once when ``out`` is a
  file or cannot be created).
- One writer at a time: a lock file beside the folder (``.NAME.lock``) is held for the whole run;
  a second run into the same folder is refused with one line.
- Outputs are staged in ``.partial-NAME-*`` beside the folder. A training run (the default)
  replaces the folder as a whole at commit, so no file of an older run survives beside a newer one.
  ``keep_others=True`` (a drive or a comparison written into a training run's folder) replaces only
  the files it writes.
- A run that fails part-way overwrites nothing; a run stopped by Ctrl-C, SIGTERM or SIGHUP still
  ends normally (the learners save what they learned). Stale stages of a run that was killed
  (SIGKILL, power loss) are removed by the next run into the same folder, which says so.
"""

from __future__ import annotations

import errno
import fcntl
import glob
import json
import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path

from linefollow.common.errors import LinefollowError

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


class RunFolder:
    def __init__(self, out: str | Path, keep_others: bool = False):
        self.out = Path(os.path.abspath(out))
        self.keep_others = keep_others
        if not self.out.name:
            raise LinefollowError(f"{out} cannot be a run folder")
        if self.out.exists() and not self.out.is_dir():
            raise LinefollowError(f"{out} exists and is not a folder")
        if not keep_others and not _replaceable(self.out):
            raise LinefollowError(f"{out} holds files that are not a linefollow run: a training "
                                  "run replaces its folder whole, so choose a new or empty --out")
        parent = self.out.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LinefollowError(f"cannot create {parent}: {exc.strerror or exc}") from None
        self._lock = _lock(parent / f".{self.out.name}.lock", self.out)
        _clean_stale(parent, self.out.name)
        try:
            self.stage = Path(tempfile.mkdtemp(prefix=f".partial-{self.out.name}-", dir=parent))
            umask = os.umask(0)
            os.umask(umask)
            self.stage.chmod(0o777 & ~umask)   # mkdtemp's 0700 would become the run folder's mode
        except OSError as exc:
            self._release()
            raise LinefollowError(f"cannot write into {parent}: {exc.strerror or exc}") from None
        self._names: list[str] = []

    def path(self, name: str) -> Path:
        """Where to write ``name`` (a file or a folder) now; it appears in the run folder at
        ``commit``, replacing what an earlier run left under that name."""
        if name not in self._names:
            self._names.append(name)
        return self.stage / name

    def write_text(self, name: str, text: str) -> None:
        self.path(name).write_text(text)

    def write_json(self, name: str, data) -> None:
        self.write_text(name, json.dumps(data, indent=2, sort_keys=True) + "\n")

    def commit(self) -> None:
        # No signal may stop the moves half-way; one that arrives now is handled right after.
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            if not self.out.exists():
                os.replace(self.stage, self.out)
            elif self.keep_others:
                for name in self._names:
                    staged, target = self.stage / name, self.out / name
                    if not staged.exists():       # asked for, never written (e.g. no tensorboard)
                        continue
                    if staged.is_dir() and target.is_dir():   # a folder replaces the last run's
                        shutil.rmtree(target)
                    os.replace(staged, target)
                shutil.rmtree(self.stage, ignore_errors=True)
            else:
                # Two renames: the old run is set aside, the new one takes its name, the old one goes.
                old = Path(tempfile.mkdtemp(prefix=f".old-{self.out.name}-", dir=self.stage.parent))
                os.replace(self.out, old / "run")
                os.replace(self.stage, self.out)
                shutil.rmtree(old, ignore_errors=True)
        finally:
            self._release()
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    def abort(self) -> None:
        """Drop what was staged; nothing (and harmless) after a commit."""
        if self._lock is None:   # committed or aborted already
            return
        shutil.rmtree(self.stage, ignore_errors=True)
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.close()   # closing the file releases the lock
            self._lock = None

    def __enter__(self) -> "RunFolder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def _lock(path: Path, out: Path):
    """An exclusive lock on ``path`` (kept open), or one error line naming the other writer."""
    try:
        f = open(path, "a+")
    except OSError as exc:
        raise LinefollowError(f"cannot write into {path.parent}: {exc.strerror or exc}") from None
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            raise LinefollowError(f"{out} is being written by another run ({holder}); "
                                  "wait for it or choose another --out") from None
        raise
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()}\n")
    f.flush()
    return f


# What every run folder holds one of: a folder with files but none of these is not replaced whole.
RUN_MARKERS = ("config.json", "records.json", "drive_config.json", "compare.md", "summary.json")


def _replaceable(out: Path) -> bool:
    """Whether a training run may replace ``out`` whole: it is new, empty or a run folder."""
    if not out.is_dir():
        return True
    names = {p.name for p in out.iterdir() if not p.name.startswith(".partial-")}
    return not names or any(m in names for m in RUN_MARKERS)


def _clean_stale(parent: Path, name: str) -> None:
    """Remove what a killed run into ``parent/name`` left behind (the caller holds its lock)."""
    out = parent / name
    name = glob.escape(name)
    for old in sorted(parent.glob(f".old-{name}-*")):
        if not out.exists() and (old / "run").is_dir():   # killed between the two renames
            os.replace(old / "run", out)
            print(f"linefollow: restored {out} (a run was killed while replacing it)",
                  file=sys.stderr)
        shutil.rmtree(old, ignore_errors=True)
    stale = sorted(parent.glob(f".partial-{name}-*"))
    if out.is_dir():
        stale += sorted(out.glob(".partial-*"))   # where earlier versions staged
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)
    if stale:
        print(f"linefollow: removed {len(stale)} unfinished output folder(s) of a killed run "
              f"into {out}", file=sys.stderr)
