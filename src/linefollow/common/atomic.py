"""Files written beside their target and renamed over it, so that a failure (a full disk, an
interrupt) leaves the old file whole and no half-written one."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


def temp_beside(path: Path) -> Path:
    """A new empty file ``.partial-NAME-*SUFFIX`` in ``path``'s folder (the suffix kept: writers
    choose their format by it), with the mode a file created there would get (mkstemp's 0600
    would become the target's)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".partial-{path.stem}-",
                               suffix=path.suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return Path(tmp)


@contextlib.contextmanager
def written_beside(path: Path):
    """Yield a temporary path beside ``path`` to write; it replaces ``path`` when the block
    ends without error and is removed when it raises."""
    tmp = temp_beside(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
