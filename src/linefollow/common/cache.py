"""linefollow's cache: arrays it can compute again but need not (a track's floor texture).

Each entry is a ``.npy`` named by a hash of everything that makes it (the caller's key), in
``$LINEFOLLOW_CACHE_DIR`` or ``$XDG_CACHE_HOME/linefollow`` (default ``~/.cache/linefollow``).
A missing, unreadable or unwritable cache only means computing again: it never fails a command.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

CACHE_ENV = "LINEFOLLOW_CACHE_DIR"
MAX_ENTRY_BYTES = 256 * 2**20   # a floor texture is a few MB; refuse to keep anything huge


def cache_dir() -> Path:
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "linefollow"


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
    path = cache_dir() / kind / f"{key}.npy"
    try:
        arr = np.load(path, allow_pickle=False)
        if arr.shape == tuple(shape) and arr.dtype == np.dtype(dtype):
            return arr
    except (OSError, ValueError, EOFError):
        pass
    arr = make()
    if arr.nbytes <= MAX_ENTRY_BYTES:
        _keep(path, arr)
    return arr


def _keep(path: Path, arr: np.ndarray) -> None:
    """Write atomically (a temporary file renamed): a parallel reader sees all or nothing."""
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
