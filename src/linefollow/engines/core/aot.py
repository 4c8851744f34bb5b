"""The serial kernels compiled ahead of time: a short command runs them without numba's import.

numba's import and its set-up at the first cached kernel cost a Q-table's ``drive`` more than
its 3 laps (docs/benchmarks.md, "Commands"). So the first time a serial kernel (``_kernels``'s
``_KERNELS``: no threads) is needed for some argument types, ``numba.pycc`` builds it into a
Python extension module kept in linefollow's cache (``common/cache.py``, folder ``kernels``),
and every later command imports that module with numpy alone and calls it as it would call
numba's bound entry point (``_kernels.bind``). The module is named by everything that makes
it: the kernel, its family (renderer and sines), the types of its arguments (worked out here
without numba: the module does not check them), the kernels' source, numba's version, Python's
and the CPU's. pycc compiles the same Python with the same LLVM for the host CPU and numba's
default flags, so the numbers are the JIT's, bit for bit (tests/test_startup.py).

pycc needs a C compiler, Python's headers and setuptools. Where one is missing, where a build
fails (kept as ``NAME.failed`` with the reason, so it is not tried at every command), or with
``LINEFOLLOW_AOT=0``, the kernel takes numba's JIT and its cache instead, as the threaded
kernels always do (pycc has no ``parallel=True``). numba marks pycc as pending deprecation; if
a later numba drops it, the build fails once and the JIT path remains.
"""

from __future__ import annotations

import contextlib
import importlib.machinery
import importlib.util
import io
import os
import platform
import shutil
import sys
import sysconfig
import tempfile
import threading
import warnings
from functools import cache
from pathlib import Path

import numpy as np

from linefollow.common import cache as lf_cache

AOT_ENV = "LINEFOLLOW_AOT"   # "0": never build nor load a compiled module
FOLDER = "kernels"
KERNELS_SOURCE = Path(__file__).with_name("_kernels.py")   # the Python every module is built from
# A module is about 0.6 MB; past this the least recently used go (each change of the kernels'
# source, numba or Python names new ones)
MAX_FOLDER_BYTES = 64 * 2**20
# One build at a time in a process: a build points tempfile.tempdir, which is the process's, into
# its own folder (_compile); two threads building at once (a ROS launch's nodes) left it
# pointing into a folder that was gone.
_BUILD_LOCK = threading.Lock()


def enabled() -> bool:
    return os.environ.get(AOT_ENV, "1") != "0"


def type_key(a) -> str:
    """What numba's ``typeof`` tells apart for an argument of the kernels: arrays by dtype,
    dimensions, layout, writeability and alignment; named tuples by class and fields; scalars
    by their numpy type. Raises TypeError for anything else (then no compiled module)."""
    if isinstance(a, np.ndarray):
        layout = "C" if a.flags.c_contiguous else "F" if a.flags.f_contiguous else "A"
        return (f"a{a.dtype.str}{a.ndim}{layout}{'' if a.flags.writeable else 'r'}"
                f"{'' if a.flags.aligned else 'u'}")
    if isinstance(a, tuple):
        kind = type(a)
        return f"{kind.__module__}.{kind.__qualname__}({','.join(map(type_key, a))})"
    if isinstance(a, (bool, int, float, np.generic)) and not isinstance(a, np.object_):
        return np.asarray(a).dtype.str
    raise TypeError(f"no compiled module for an argument of type {type(a).__name__}")


@cache
def _build_key() -> str:
    """The kernels' source, numba's version, Python's and the CPU's: what every module's name
    depends on beside its kernel and types."""
    spec = importlib.util.find_spec("numba")
    numba_version = b""
    if spec is not None and spec.origin:
        with contextlib.suppress(OSError):
            numba_version = (Path(spec.origin).parent / "_version.py").read_bytes()
    return lf_cache.key_of(KERNELS_SOURCE.read_bytes(), numba_version, sys.version,
                           platform.machine(), _cpu())


def _cpu() -> str:
    """The CPU's model and features (the modules are built for the host CPU)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            lines = [ln for ln in f if ln.startswith(("model name", "flags"))]
        return "".join(sorted(set(lines)))
    except OSError:
        return platform.processor()


def _module_name(kernel: str, family: str, args: tuple) -> str:
    types = ";".join(type_key(a) for a in args)
    return f"lf_{kernel}{family}_{lf_cache.key_of(_build_key(), kernel, family, types)[:20]}"


def _path(module: str) -> Path:
    return lf_cache.cache_dir() / FOLDER / (module + importlib.machinery.EXTENSION_SUFFIXES[0])


def load(kernel: str, family: str, args: tuple):
    """The compiled ``kernel`` of ``family`` for the types of ``args``, or None when no module
    holds it (or compiled modules are off)."""
    if not enabled():
        return None
    try:
        module = _module_name(kernel, family, args)
    except TypeError:
        return None
    path = _path(module)
    if not path.is_file():
        return None
    try:
        spec = importlib.util.spec_from_file_location(module, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        fn = getattr(mod, kernel)
    except (ImportError, OSError, AttributeError):
        return None
    lf_cache.touch(path)
    return fn


def buildable() -> str | None:
    """Why no module can be built here, or None when one can."""
    if not enabled():
        return f"{AOT_ENV}=0"
    if importlib.util.find_spec("numba") is None:
        return "numba is not installed"
    if importlib.util.find_spec("setuptools") is None:
        return "setuptools is not installed"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        return "Python's headers are not installed (Debian: python3-dev)"
    compiler = (os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:
        return f"no C compiler ({compiler})"
    return None


def build(kernel: str, family: str, args: tuple, py_func, before=None):
    """Build ``py_func()`` (the kernel's Python source, as ``_kernels`` jits it) for the types
    of ``args`` into a module in the cache and return it loaded; None when it cannot be built
    (or failed to before). ``before()`` is called just before a build begins."""
    if buildable() is not None:   # first: with LINEFOLLOW_AOT=0 (the tests) nothing is hashed
        return None
    try:
        module = _module_name(kernel, family, args)
    except TypeError:
        return None
    path = _path(module)
    failed = path.with_name(module + ".failed")
    if failed.exists():
        return None
    if before is not None:
        before()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _compile(module, kernel, args, py_func(), path)
        lf_cache.trim(path.parent, MAX_FOLDER_BYTES, importlib.machinery.EXTENSION_SUFFIXES[0])
    except Exception as err:  # noqa: BLE001 (any failure: numba's JIT takes over)
        with contextlib.suppress(OSError):
            failed.write_text(f"{type(err).__name__}: {err}\n")
        return None
    return load(kernel, family, args)


def _compile(module: str, kernel: str, args: tuple, py_func, path: Path) -> None:
    import numba
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # pycc's pending deprecation, said in the docstring
        from numba.pycc import CC
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".build-") as tmp:
        # pycc and its compiler checks make folders with tempfile.mkdtemp() and leave some
        # behind (all, when a build fails); made inside tmp, they go with it. (Removing
        # pycc-build-MODULE-* from /tmp afterwards removed the folder of another command
        # building the same module at once, and that build failed.)
        with _BUILD_LOCK:
            saved, tempfile.tempdir = tempfile.tempdir, tmp
            try:
                cc = CC(module, source_module=sys.modules[py_func.__module__])
                cc.output_dir = tmp
                cc.target_cpu = "host"  # the JIT's target too: the same code
                cc.use_nrt = False      # as the JIT's kernels (_nrt=False): they allocate nothing
                # the argument types only: numba infers the return type, as the JIT does
                cc.export(kernel, tuple(numba.typeof(a) for a in args))(py_func)
                with contextlib.redirect_stdout(io.StringIO()):
                    cc.compile()
            finally:
                tempfile.tempdir = saved
        os.replace(Path(tmp) / cc.output_file, path)
