"""Reading a user's ``.npy`` file safely: no pickles, no allocation its header alone asks for."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError


def read_npy(path: str | Path, max_elements: int,
             error: type[LinefollowError] = LinefollowError) -> np.ndarray:
    """The array in ``path``, refused with ``error`` (one line) when it is not a plain ``.npy``
    (a ``.npz``, a pickle, a truncated file) or when its header claims more than ``max_elements``.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            if f.read(2) == b"PK":
                raise error(f"{path}: is a .npz archive (or another zip), not a .npy file")
            f.seek(0)
            version = np.lib.format.read_magic(f)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read_header(f)   # the header only: nothing is allocated yet
            if dtype.hasobject:
                raise error(f"{path}: holds Python objects; only plain numeric .npy files are read")
            n = math.prod(shape)
            if n > max_elements:
                raise error(f"{path}: its header claims {n:,} entries, more than the "
                            f"{max_elements:,} this reads")
            f.seek(0)
            return np.load(f, allow_pickle=False)
    except LinefollowError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise error(f"{path}: not a readable .npy file ({exc})") from None
