"""common/cache.py: entries are kept and read back; past the size limit of a kind the least
recently used go, never one just written or read."""

from __future__ import annotations

import os

import numpy as np

from linefollow.common import cache


def _entry(key: str, fill: int) -> np.ndarray:
    return cache.cached_array("test", key, (1000,), np.uint8, lambda: np.full(1000, fill, np.uint8))


def test_the_least_recently_used_entries_go_past_the_limit(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(cache, "MAX_KIND_BYTES", 3500)   # three entries of ~1.1 kB fit
    folder = tmp_path / "test"
    for i, key in enumerate("abc"):
        _entry(key, i)
        os.utime(folder / f"{key}.npy", (1000 + i, 1000 + i))   # a, b, c: oldest first
    assert _entry("a", 9)[0] == 0                 # read from the cache (not made again) ...
    _entry("d", 3)                                # ... so b, now the oldest, goes for d
    assert sorted(p.stem for p in folder.glob("*.npy")) == ["a", "c", "d"]
    assert _entry("b", 7)[0] == 7                 # made again
