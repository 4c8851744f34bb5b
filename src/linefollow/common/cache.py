"""linefollow's cache: what it can compute again but need not (a track's floor texture; the
kernels built ahead of time, ``engines/core/aot.py``).

Each array is a ``.npy`` named by a hash of everything that makes it (the caller's key), in
``$LINEFOLLOW_CACHE_DIR`` or ``$XDG_CACHE_HOME/linefollow`` (default ``~/.cache/linefollow``).
A missing, unreadable or unwritable cache only means computing again: it never fails a command.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:   # numpy only where an array is read or kept: cache_dir is for every command
    import numpy as np

CACHE_ENV = "LINEFOLLOW_CACHE_DIR"
MAX_ENTRY_BYTES = 256 * 2**20   # a floor texture is a few MB; refuse to keep anything huge
# All entries of a kind together: past this the least recently used go (a sweep over thousands
# of random tracks kept 1.8 GB of floors here).
MAX_KIND_BYTES = 1024 * 2**20


def cache_dir() -> Path:
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "linefollow"


TORCH_CACHE_ENV = "TORCHINDUCTOR_CACHE_DIR"


def keep_torch_cache_here() -> None:
    """Point torch's compiler cache into linefollow's cache, unless the user has set it: torch
    makes $TMPDIR/torchinductor_USER when it first builds an optimiser (we compile nothing with
    it), a folder no command or script of ours should leave in the temp folder. Called by the
    command line and by the scripts that load models, not on import (a program that imports
    linefollow keeps torch's environment as it set it)."""
    os.environ.setdefault(TORCH_CACHE_ENV, str(cache_dir() / "torchinductor"))


def key_of(*parts: bytes | str) -> str:
    h = hashlib.sha256()
    for p in parts:
        data = p.encode() if isinstance(p, str) else p
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:32]


def cached_array(kind: str, key: str, shape: tuple, dtype, make: Callable[[], np.ndarray]
                 ) -> np.ndarray:
    """The array ``make()`` returns, read from the cache when an entry of ``kind`` and ``key``
    with this shape and dtype is there, else made and kept."""
    import numpy as np

    path = cache_dir() / kind / f"{key}.npy"
    try:
        arr = np.load(path, allow_pickle=False)
        if arr.shape == tuple(shape) and arr.dtype == np.dtype(dtype):
            touch(path)
            return arr
    except (OSError, ValueError, EOFError):
        pass
    arr = make()
    if arr.nbytes <= MAX_ENTRY_BYTES:
        _keep(path, arr)
        trim(path.parent, MAX_KIND_BYTES)
    return arr


def touch(path: Path) -> None:
    """Mark an entry used now (its modification time): ``trim`` removes the least recent."""
    try:
        os.utime(path)
    except OSError:
        pass


def trim(folder: Path, limit: int, suffix: str = ".npy") -> None:
    """Remove the least recently used entries of ``folder`` until they take at most ``limit``
    bytes together. Only our own entries (named ``*suffix``); a race with another process is
    harmless."""
    try:
        entries = [(e.stat().st_mtime, e.stat().st_size, e.path) for e in os.scandir(folder)
                   if e.name.endswith(suffix) and e.is_file()]
    except OSError:
        return
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries):
        if total <= limit:
            break
        try:
            os.unlink(path)
            total -= size
        except OSError:
            pass


def _keep(path: Path, arr: np.ndarray) -> None:
    """Write atomically (a temporary file renamed): a parallel reader sees all or nothing."""
    import numpy as np

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.save(f, arr, allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        try:
            os.unlink(tmp)
        except (OSError, UnboundLocalError):
            pass
