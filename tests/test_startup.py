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
    import numba

    monkeypatch.setattr(_kernels, "_noted", [])
    monkeypatch.setattr(_kernels, "_cached", lambda kernel, sig: True)
    _kernels.bind(numba.njit(lambda x: x + 1), 1.0)
    assert "compiling" not in capsys.readouterr().err       # in the cache: nothing said
    monkeypatch.setattr(_kernels, "_cached", lambda kernel, sig: False)
    _kernels.bind(numba.njit(lambda x: x + 2), 1.0)
    _kernels.bind(numba.njit(lambda x: x + 3), 1.0)   # a second one: no second note
    assert capsys.readouterr().err.count("compiling the simulator once") == 1


def test_the_cache_lookup_finds_a_loaded_kernel(race_city):
    from linefollow.engines.core import _kernels
    from linefollow.engines.core.simulator import Simulator

    if not _kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    sim = Simulator(race_city, 1)
    sim.reset()          # compiled now if it was not: the cache holds it
    step = _kernels.kernel("step")
    assert _kernels._cached(step, next(iter(step.overloads)))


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


_TRAIN = """
import contextlib, io, sys
from linefollow.cli.app import main
with contextlib.redirect_stdout(io.StringIO()):
    main(["train", "--seed", "3", "--episodes", "200", "--out", sys.argv[1]])
print("numba" in sys.modules)
"""


def _train(out, **env):
    import os

    run = subprocess.run([sys.executable, "-c", _TRAIN, str(out)], capture_output=True, text=True,
                         check=True, env=dict(os.environ, **env))
    return run.stdout.strip(), run.stderr


def _results(out) -> tuple:
    import json

    greedy = json.loads((out / "records.json").read_text())["greedy"]
    return (out / "q_table.npy").read_bytes(), (out / "episodes.csv").read_bytes(), greedy


def test_kernels_built_ahead_of_time_run_without_numba_and_give_the_jits_bytes(tmp_path):
    """The first train builds its three kernels into linefollow's cache (with the one note);
    the next runs them without importing numba, and the Q-table, the episodes and the greedy
    drive are byte for byte those of numba's JIT."""
    from linefollow.engines.core import _kernels, aot

    if not _kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    cache = tmp_path / "cache"
    own = {"LINEFOLLOW_AOT": "1", "LINEFOLLOW_CACHE_DIR": str(cache)}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("LINEFOLLOW_AOT", "1")
        if aot.buildable() is not None:
            pytest.skip(f"no module can be built here: {aot.buildable()}")
    assert _train(tmp_path / "jit", LINEFOLLOW_AOT="0")[0] == "True"
    imported, err = _train(tmp_path / "built", **own)
    assert "compiling the simulator once" in err
    built = sorted(p.name.split(".")[0].rsplit("_", 1)[0][3:] for p in (cache / aot.FOLDER).glob("lf_*"))
    assert built == ["look_some", "qlearning_run", "step"], built
    imported, err = _train(tmp_path / "loaded", **own)
    assert imported == "False" and "compiling" not in err
    assert _results(tmp_path / "loaded") == _results(tmp_path / "built") == _results(tmp_path / "jit")


def test_a_module_that_does_not_load_or_cannot_be_built_leaves_the_kernel_to_numba(
        tmp_path, monkeypatch):
    import numpy as np

    from linefollow.engines.core import aot

    monkeypatch.setenv("LINEFOLLOW_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("LINEFOLLOW_AOT", "1")
    args = (np.zeros(3), 2)
    path = aot._path(aot._module_name("step", "", args))
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a module")               # corrupt, or from elsewhere
    assert aot.load("step", "", args) is None
    path.unlink()
    assert aot.load("step", "", args) is None       # none there
    module = aot._module_name("step", "", args)
    (path.parent / f"{module}.failed").write_text("a build that failed once")
    began = []
    assert aot.build("step", "", args, lambda: lambda a, n: n, lambda: began.append(1)) is None
    assert not began                                # not tried again, nor noted
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    assert "no C compiler" in aot.buildable()
    assert aot.build("step", "", args, lambda: lambda a, n: n) is None
    monkeypatch.setenv("LINEFOLLOW_AOT", "0")
    assert aot.buildable() == "LINEFOLLOW_AOT=0"


def _plus_one(n):
    return n + 1


def test_a_build_leaves_the_build_folders_of_other_commands_alone(tmp_path, monkeypatch):
    """Two commands building one module at once: neither removes the other's pycc folder, and
    a build leaves nothing in the temporary folder."""
    import tempfile

    from linefollow.engines.core import aot

    monkeypatch.setenv("LINEFOLLOW_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("LINEFOLLOW_AOT", "1")
    if aot.buildable() is not None:
        pytest.skip(f"no module can be built here: {aot.buildable()}")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    other = tmp_path / "tmp" / f"pycc-build-{aot._module_name('plus_one', '', (2,))}-other"
    other.mkdir(parents=True)
    plus_one = aot.build("plus_one", "", (2,), lambda: _plus_one)
    assert plus_one is not None and plus_one(2) == 3
    assert [p.name for p in (tmp_path / "tmp").iterdir()] == [other.name]


def _plus_two(n):
    return n + 2


def test_two_threads_building_at_once_leave_the_temporary_folder_as_it_was(tmp_path,
                                                                           monkeypatch):
    """A build points ``tempfile.tempdir`` into its own folder for pycc and puts it back: two
    threads of one process (a ROS launch's nodes) building at once must not leave it pointing
    into a build folder that is gone."""
    import tempfile
    import threading

    from linefollow.engines.core import aot

    monkeypatch.setenv("LINEFOLLOW_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("LINEFOLLOW_AOT", "1")
    if aot.buildable() is not None:
        pytest.skip(f"no module can be built here: {aot.buildable()}")
    before = str(tmp_path / "tmp")
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", before)
    start = threading.Barrier(2)
    built = {}

    def build(name, fn):
        start.wait()
        built[name] = aot.build(name, "", (2,), lambda: fn)

    threads = [threading.Thread(target=build, args=a)
               for a in (("plus_one", _plus_one), ("plus_two", _plus_two))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert built["plus_one"](2) == 3 and built["plus_two"](2) == 4
    assert tempfile.tempdir == before


def test_the_types_that_name_a_built_module_are_those_numba_tells_apart():
    import numpy as np

    from linefollow.engines.core import _kernels, aot

    a = np.zeros((2, 3))
    keys = {aot.type_key(x) for x in (a, a.T, a[:, ::2], a.astype(np.float32), np.zeros(3), 1,
                                      1.0, True, np.int32(1))}
    assert len(keys) == 9
    ro = np.zeros(3)
    ro.flags.writeable = False
    assert aot.type_key(ro) != aot.type_key(np.zeros(3))
    robots = _kernels.Start(*[np.zeros(2)] * 6)
    assert aot.type_key(robots).startswith("linefollow.engines.core._kernels.Start(")
    with pytest.raises(TypeError):
        aot.type_key("a string")
