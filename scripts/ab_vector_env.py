"""This checkout's native vector env against an older checkout's and CartPoleVectorEnv, in one
process, timed in alternating slices: a before/after that a drifting machine keeps.

    .venv/bin/python scripts/ab_vector_env.py OLD_CHECKOUT [--n 4096] [--rounds 15] [--clock cpu]
        [--renderer analytic] [--trig libm] [--old-renderer analytic] [--old-trig T]

OLD_CHECKOUT is a folder holding an older ``src/linefollow`` (``git worktree add --detach DIR
COMMIT``). Its package is copied to a temporary folder as ``linefollow_old``, each of its
imports of ``linefollow`` renamed to the copy, so both codes run side by side; the script
exits if the older env's simulator is not the copy's. Each round times the three envs
one after the other for at least ``--slice`` seconds each (``bench._timed_once`` of
``bench._stepping``, the bench's own work), in a rotating order; the figures are medians
over the rounds of each rate and of each round's ratios. ``--clock cpu`` (default) counts the
CPU time of the measuring thread (set NUMBA_NUM_THREADS=1: one thread); ``--clock wall`` counts
wall time, for two threads. ``--renderer`` and ``--trig`` set this checkout's camera renderer
and sines (``PhysicsConfig.trig``), ``--old-renderer`` and ``--old-trig`` the older one's
(default: its defaults).
Random actions, autoresets included, as in ``make bench``.
"""

from __future__ import annotations

import argparse
import glob
import importlib
import os
import re
import shutil
import statistics
import sys
import tempfile
import time
import warnings

import gymnasium as gym

# "linefollow" as a module name (``linefollow.x``, ``import linefollow``), not in
# "linefollow_old" nor in the env id "linefollow/LineFollow-v0"
_OWN_NAME = re.compile(r"\blinefollow(?=\.|\s|$|,)")


def _old_env(env_class, n: int, renderer: str | None, trig: str | None):
    """The older checkout's vector env, with its defaults or ``renderer`` and ``trig``."""
    if renderer is None and trig is None:
        return env_class(n)
    c = importlib.import_module("linefollow_old.config")
    cam = c.CameraConfig() if renderer is None else c.CameraConfig(renderer=renderer)
    phys = c.PhysicsConfig() if trig is None else c.PhysicsConfig(trig=trig)
    return env_class(n, sim_cfg=c.SimConfig(camera=cam, physics=phys))


def _load_old(checkout: str, tmp: str):
    """The older checkout's LineFollowVectorEnv, from a copy of its package named
    ``linefollow_old`` in which every import of ``linefollow`` names the copy: the package
    imports itself absolutely, and a copy left as it was ran this checkout's kernels."""
    src = os.path.join(checkout, "src", "linefollow")
    if not os.path.isdir(src):
        raise SystemExit(f"{checkout}: no src/linefollow there")
    dst = os.path.join(tmp, "linefollow_old")
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__"))
    for path in glob.glob(os.path.join(dst, "**", "*.py"), recursive=True):
        with open(path, encoding="utf-8") as f:
            text = f.read()
        with open(path, "w", encoding="utf-8") as f:
            f.write(_OWN_NAME.sub("linefollow_old", text))
    sys.path.insert(0, tmp)
    with warnings.catch_warnings():   # its env id is this checkout's: registered again
        warnings.simplefilter("ignore")
        env_class = importlib.import_module("linefollow_old.env").LineFollowVectorEnv
    if not env_class.__module__.startswith("linefollow_old."):
        raise SystemExit(f"{checkout}: its vector env came from {env_class.__module__}")
    return env_class


def _runs_its_own(env, checkout: str) -> None:
    """Exit unless the older env steps with the copy's simulator and kernels."""
    sim = type(env.sim).__module__
    kernels = sys.modules.get("linefollow_old.engines.core._kernels")
    if not sim.startswith("linefollow_old.") or kernels is None:
        raise SystemExit(f"{checkout}: its env runs {sim}, not the copy's simulator")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old", help="an older checkout (its src/linefollow)")
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--slice", type=float, default=0.2, help="seconds per env and round")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    ap.add_argument("--renderer", default="texture", help="this checkout's camera renderer")
    ap.add_argument("--trig", default=None,
                    help="this checkout's sines (PhysicsConfig.trig; default: its default)")
    ap.add_argument("--old-renderer", default=None, help="the older checkout's camera renderer")
    ap.add_argument("--old-trig", default=None, help="the older checkout's sines")
    a = ap.parse_args()
    clock = time.thread_time if a.clock == "cpu" else time.perf_counter
    from linefollow.config import CameraConfig, PhysicsConfig, SimConfig
    from linefollow.env.gym_env import LineFollowVectorEnv
    from linefollow.tools import bench

    a.trig = a.trig or PhysicsConfig().trig
    cfg = SimConfig(camera=CameraConfig(renderer=a.renderer), physics=PhysicsConfig(trig=a.trig))

    with tempfile.TemporaryDirectory() as tmp:
        old_env = _load_old(a.old, tmp)
        cart = gym.make_vec("CartPole-v1", num_envs=a.n, vectorization_mode="vector_entry_point")
        old = _old_env(old_env, a.n, a.old_renderer, a.old_trig)
        _runs_its_own(old, a.old)
        works = {"new": bench._stepping(LineFollowVectorEnv(a.n, sim_cfg=cfg), a.n),
                 "old": bench._stepping(old, a.n),
                 "cartpole": bench._stepping(cart, a.n)}
        rates = {k: [] for k in works}
        names = list(works)
        for r in range(a.rounds):
            for name in names[r % 3:] + names[:r % 3]:
                rates[name].append(bench._timed_once(works[name], a.slice, clock))
    unit = "per CPU-s" if a.clock == "cpu" else "per s"
    print(f"N = {a.n}, clock {a.clock}, renderer {a.renderer}, trig {a.trig}, old renderer "
          f"{a.old_renderer or '(its default)'}, NUMBA_NUM_THREADS="
          f"{os.environ.get('NUMBA_NUM_THREADS', '(unset)')}, {a.rounds} rounds, load average "
          f"{os.getloadavg()}")
    for name, rs in rates.items():
        print(f"{name}: {statistics.median(rs) / 1e6:.2f} M env-steps {unit}")
    for x, y in (("new", "old"), ("new", "cartpole"), ("old", "cartpole")):
        q = [p / s for p, s in zip(rates[x], rates[y], strict=True)]
        print(f"{x} / {y}: median {statistics.median(q):.3f} (rounds {min(q):.3f} to "
              f"{max(q):.3f})")


if __name__ == "__main__":
    main()
