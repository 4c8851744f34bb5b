"""Run folders: every output of a run is staged, then moved into place only when the run ends.

The policy every command that writes a run follows:

- The destination is checked before any work (``RunFolder(out)`` raises at once when ``out`` is a
  file or cannot be created).
- One writer at a time: a lock file beside the folder (``.NAME.lock``) is held for the whole run;
  a second run into the same folder is refused with one line. The run removes it as it ends.
- Outputs are staged in ``.partial-NAME-*`` beside the folder. A training run (the default)
  replaces the folder as a whole at commit, so no file of an older run survives beside a newer one.
  ``keep_others=True`` (a drive or a comparison written into a training run's folder) replaces only
  the files it writes; with ``replace_ours=True`` too (``train --seeds``, whose seed folders are
  written in place) it removes the rest of what linefollow wrote there before.
- Only what linefollow wrote is ever replaced: every commit lists the names it wrote in the
  folder's ``.linefollow.json`` (a drive into a folder of notes lists its own files, not the
  notes), and a training run replaces a folder whole only when that list holds every entry in
  it; any other folder is refused with one line, before the work (and, should files appear in it
  during the run, the run is put into a new sibling folder at commit).
- A run that fails part-way overwrites nothing; a run stopped by Ctrl-C, SIGTERM or SIGHUP still
  ends normally (the learners save what they learned). Stale stages of a run that was killed
  (SIGKILL, power loss) are removed by the next run into the same folder, which says so.
"""

from __future__ import annotations

import contextlib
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
    def __init__(self, out: str | Path, keep_others: bool = False, replace_ours: bool = False):
        self.out = Path(os.path.abspath(out))
        self.keep_others = keep_others
        # with keep_others: at commit, what linefollow wrote here before and this run did not
        # goes too (``train --seeds``, whose seed folders are written in place, so that the
        # folder cannot be replaced whole; files linefollow did not write stay)
        self.replace_ours = replace_ours
        if not self.out.name:
            raise LinefollowError(f"{out} cannot be a run folder")
        _check_utf8(self.out)
        if self.out.exists() and not self.out.is_dir():
            raise LinefollowError(f"{out} exists and is not a folder")
        if not keep_others and not _replaceable(self.out):
            raise LinefollowError(f"{out} holds files linefollow did not write (a training run "
                                  "replaces its folder whole): choose a new or empty --out")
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
        self._claimed: list[str] = []

    def claim(self, name: str) -> None:
        """List ``name`` as ours at commit although it was written straight into the folder
        (``train --seeds``' seed folders, which are run folders of their own)."""
        self._claimed.append(name)

    def path(self, name: str) -> Path:
        """Where to write ``name`` (a file or a folder) now; it appears in the run folder at
        ``commit``, replacing what an earlier run left under that name."""
        if name not in self._names:
            if self.keep_others and (self.out / name).exists() and name not in ours(self.out):
                raise LinefollowError(f"{self.out / name} was not written by linefollow: it is "
                                      "not replaced; choose another --out")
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
            written = [n for n in self._names + self._claimed
                       if (self.stage / n).exists() or n in self._claimed]
            if not self.keep_others and self.out.exists() and not _replaceable(self.out):
                self.out = _free_sibling(self.out)   # files of someone else's appeared meanwhile
            if not self.out.exists():
                _write_manifest(self.stage, written)
                os.replace(self.stage, self.out)
            elif self.keep_others:
                self._move_into(written)
            else:
                # Two renames: the old run is set aside, the new one takes its name, the old one goes.
                _write_manifest(self.stage, written)
                old = Path(tempfile.mkdtemp(prefix=f".old-{self.out.name}-", dir=self.stage.parent))
                os.replace(self.out, old / "run")
                os.replace(self.stage, self.out)
                shutil.rmtree(old, ignore_errors=True)
        finally:
            self._release()
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    def _move_into(self, written: list[str]) -> None:
        """Our files into an existing folder, beside what is there; the folder's list of ours
        gains them (and only them)."""
        for name in self._names:
            staged, target = self.stage / name, self.out / name
            if not staged.exists():       # asked for, never written (e.g. no tensorboard)
                continue
            if staged.is_dir() and target.is_dir():   # a folder replaces the last run's
                shutil.rmtree(target)
            os.replace(staged, target)
        shutil.rmtree(self.stage, ignore_errors=True)
        if self.replace_ours:
            _remove_ours(self.out, set(written))
            kept = []
        else:
            kept = ours(self.out)
        _write_manifest(self.out, sorted(set(kept) | set(written)))

    def abort(self) -> None:
        """Drop what was staged; nothing (and harmless) after a commit."""
        if self._lock is None:   # committed or aborted already
            return
        shutil.rmtree(self.stage, ignore_errors=True)
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            # removed while still held, so that no file is left beside the folder: a run that
            # opened it meanwhile finds its lock on a file no longer there, and tries again
            with contextlib.suppress(OSError):
                os.unlink(self._lock.name)
            self._lock.close()   # closing the file releases the lock
            self._lock = None

    def __enter__(self) -> "RunFolder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def optional(out: str | Path | None, keep_others: bool = True):
    """``RunFolder(out, keep_others)`` for a command whose ``--out`` may be left out: opened
    before the work like any run folder; a stand-in that gives None without one."""
    if out is None:
        return contextlib.nullcontext()
    return RunFolder(out, keep_others=keep_others)


def _check_utf8(path: Path) -> None:
    """One line, before anything is created, for a name that is not valid UTF-8: the records
    (JSON, markdown, the printed next commands) name it and could not be written."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        shown = os.fsencode(path).decode("utf-8", "backslashreplace")
        raise LinefollowError(f"{shown}: not a valid UTF-8 name (the records linefollow writes "
                              "name it): choose another --out") from None


def check_file(path: str | Path, option: str = "--out") -> Path:
    """A file a command writes when its work is done, checked before the work: a UTF-8 name,
    not a folder, in a folder that exists and may be written."""
    path = Path(path)
    _check_utf8(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise LinefollowError(f"{option} {path} is a folder, not a file")
    if not parent.is_dir():
        raise LinefollowError(f"{option} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise LinefollowError(f"{option} {path}: not writable here")
    return path


def _lock(path: Path, out: Path):
    """An exclusive lock on ``path`` (kept open), or one error line naming the other writer."""
    while True:
        f = _locked(path, out)
        if _still_at(f, path):
            break
        f.close()    # its holder removed it as it let go (``RunFolder._release``)
    try:
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}\n")
        f.flush()
    except OSError as exc:   # a full disk: no empty lock file may stay beside the folder
        with contextlib.suppress(OSError):
            os.unlink(path)  # while still held, as ``RunFolder._release`` does
        with contextlib.suppress(OSError):
            f.close()        # its flush fails the same way; the file is closed all the same
        raise LinefollowError(f"cannot write {path}: {exc.strerror or exc}") from None
    return f


def _locked(path: Path, out: Path):
    """``path`` opened and locked, or one error line naming the writer that holds it."""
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
    return f


def _still_at(f, path: Path) -> bool:
    """Whether the open file ``f`` is still the file at ``path``."""
    try:
        here, held = os.stat(path), os.fstat(f.fileno())
    except FileNotFoundError:
        return False
    return (here.st_dev, here.st_ino) == (held.st_dev, held.st_ino)


MANIFEST = ".linefollow.json"   # in every folder linefollow wrote: the names it wrote there


def _write_manifest(folder: Path, names: list[str]) -> None:
    (folder / MANIFEST).write_text(json.dumps({"written_by": "linefollow",
                                               "files": sorted(set(names))}, indent=1) + "\n")


def ours(folder: Path) -> list[str]:
    """The names linefollow wrote into ``folder`` (its ``.linefollow.json``), or []."""
    try:
        data = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return []
    if not isinstance(data, dict) or data.get("written_by") != "linefollow" \
            or not isinstance(data.get("files"), list):
        return []
    files = data["files"]
    return [f for f in files if isinstance(f, str)]


def _remove_ours(folder: Path, keep: set[str]) -> None:
    """Remove what ``folder``'s list says linefollow wrote there, but for ``keep``."""
    for name in set(ours(folder)) - keep:
        if name in ("", ".", "..", MANIFEST) or os.sep in name or "/" in name:
            continue   # a list edited by hand names only entries of the folder itself
        path = folder / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()


def _replaceable(out: Path) -> bool:
    """Whether a training run may replace ``out`` whole: it is new or empty, or linefollow wrote
    every entry in it (its list, the list itself, the locks of its listed sub-runs, stages)."""
    if not out.is_dir():
        return True
    listed = set(ours(out))
    ignored = {MANIFEST} | {f".{n}.lock" for n in listed}
    return all(p.name in listed or p.name in ignored or p.name.startswith(".partial-")
               for p in out.iterdir())


def _free_sibling(out: Path) -> Path:
    """``out-2``, ``out-3``, ...: the first that does not exist (said on stderr)."""
    n = 2
    while out.with_name(f"{out.name}-{n}").exists():
        n += 1
    new = out.with_name(f"{out.name}-{n}")
    print(f"linefollow: {out} now holds files linefollow did not write: this run is saved in "
          f"{new}", file=sys.stderr)
    return new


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
