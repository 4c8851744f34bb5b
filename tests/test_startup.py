"""What a command loads before its work: no gymnasium or numba for --help and tracks, the env
registered whenever gymnasium is imported, a note when the kernels compile for the first time."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                         capture_output=True, text=True, check=True)
    return set(out.stdout.split())


@pytest.mark.parametrize("argv", [["--help"], ["tracks"]])
def test_help_and_tracks_import_neither_gymnasium_nor_numba(argv):
    code = ("import contextlib, io\nfrom linefollow.cli.app import main\n"
            f"with contextlib.redirect_stdout(io.StringIO()): main({argv!r})")
    loaded = _modules_after(code)
    assert "linefollow.cli.app" in loaded
    assert "gymnasium" not in loaded and "numba" not in loaded


@pytest.mark.parametrize("order", ["import linefollow, gymnasium", "import gymnasium, linefollow",
                                   "import linefollow; from gymnasium.envs import registration"])
def test_the_env_is_registered_whichever_is_imported_first(order):
    out = subprocess.run([sys.executable, "-c", f"{order}\nimport gymnasium\n"
                          "print('linefollow/LineFollow-v0' in gymnasium.registry)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_a_first_compilation_is_noted_once_on_stderr(monkeypatch, capsys):
    from linefollow.engines.core import _kernels

    if not _kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    monkeypatch.setattr(_kernels, "_noted", [])
    monkeypatch.setattr(_kernels, "_cached", lambda kernel, sig: True)
    _kernels.bind(_kernels.numba.njit(lambda x: x + 1), 1.0)
    assert "compiling" not in capsys.readouterr().err       # in the cache: nothing said
    monkeypatch.setattr(_kernels, "_cached", lambda kernel, sig: False)
    _kernels.bind(_kernels.numba.njit(lambda x: x + 2), 1.0)
    _kernels.bind(_kernels.numba.njit(lambda x: x + 3), 1.0)   # a second one: no second note
    assert capsys.readouterr().err.count("compiling the simulator once") == 1


def test_the_cache_lookup_finds_a_loaded_kernel(race_city):
    from linefollow.engines.core import _kernels
    from linefollow.engines.core.simulator import Simulator

    if not _kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    sim = Simulator(race_city, 1)
    sim.reset()          # compiled now if it was not: the cache holds it
    sig = next(iter(_kernels.step.overloads))
    assert _kernels._cached(_kernels.step, sig)


_CACHED_LOAD = """
import sys
import numpy as np
from linefollow.engines.core.simulator import Simulator
from linefollow.world.track import race_city
track = race_city()
fast, slow = Simulator(track, 1), Simulator(track, 1, backend="numpy")
a, b = fast.reset(), slow.reset()
for _ in range(30):
    a, b = fast.step_wheels(np.array([[22.0, 19.0]])), slow.step_wheels(np.array([[22.0, 19.0]]))
same = np.array_equal(a.image, b.image) and np.array_equal(fast.x, slow.x)
print(fast.backend, same, "numba.cpython.mathimpl" in sys.modules)
from linefollow.engines.core import _kernels   # the threaded kernel, from the cache too
n = 2 * _kernels.PARALLEL_FROM + 3
big, ref = Simulator(track, n), Simulator(track, n, backend="numpy")
big._pace = [float("inf"), 0.0]                # it looks faster: it is used
big.reset(), ref.reset()
for _ in range(5):
    c, d = big.step(np.arange(n) % 7), ref.step(np.arange(n) % 7)
print(np.array_equal(c.image, d.image), big._pace[1] > 0.0 or _kernels.THREADS < 2)
"""


def test_a_cached_kernel_loads_without_numbas_compiler_set_up():
    """A kernel in numba's cache is loaded without the set-up numba's compiler needs (its typing
    and lowering registries, numba.cpython.mathimpl among them: a tenth of a drive's CPU), and
    steps as the numpy path does; a threaded kernel (it needs numba's runtime, which that set-up
    starts) loaded from the cache steps too."""
    from linefollow.engines.core import _kernels

    if not _kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    run = [sys.executable, "-c", _CACHED_LOAD]
    subprocess.run(run, capture_output=True, text=True, check=True)   # compiles if not cached
    out = subprocess.run(run, capture_output=True, text=True, check=True).stdout.split()
    assert out == ["numba", "True", "False", "True", "True"]
