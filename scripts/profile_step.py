"""Where the time of one native vector env step goes, in nanoseconds per robot.

    .venv/bin/python scripts/profile_step.py [--n 4096] [--frames 200] [--renderer analytic]
        [--trig libm]

Times, on one thread (numba's compiled kernels called directly), each piece of a frame of N
robots at random actions on race_city with the default (Gazebo-calibrated) drivetrain: the
drivetrain's sub-steps, the projection onto the line, the camera row (texel index, texel
gather; or the analytic rows), perception, then the whole compiled step, then the env layers
above it (Simulator and LineFollowVectorEnv, autoresets included: its fused step, in one
compiled call with the autoreset, and the general path that other modes take).

The pieces are timed in situ: the robots' state before each of ``--frames`` frames of a real
run (a new random action every frame, lost robots reset) is recorded, and each piece is timed
from it after the pieces before it in the frame (not timed). Robots that stand still would
show a projection that walks no segment (12.9 ns, where it is about 29). Each figure is the
median of 5 passes, in CPU time of the thread (``time.thread_time``: time the scheduler gives
other processes on a loaded machine is not counted). Needs numba (the "fast" extra).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import types

import numba
import numpy as np

from linefollow.config import RENDERERS, TRIG, CameraConfig, PhysicsConfig, SimConfig
from linefollow.engines.core import _kernels as K
from linefollow.engines.core.simulator import Simulator
from linefollow.env.gym_env import LineFollowVectorEnv
from linefollow.world.track import race_city


@numba.njit(cache=False, nogil=True, _nrt=False)
def _drive_all(wheels, robots, drive):
    for i in range(wheels.shape[0]):
        K._drive(i, wheels[i, 0], wheels[i, 1], robots, drive)


@numba.njit(cache=False, nogil=True, _nrt=False)
def _drive_lanes(wheels, robots, drive, lanes):
    K._drive_range(np.uint64(0), np.uint64(wheels.shape[0]), wheels, robots, drive, lanes)


@numba.njit(cache=False, nogil=True, _nrt=False)
def _project_all(robots, line):
    for i in range(robots.x.shape[0]):
        K._project(i, robots, line)


@numba.njit(cache=False, nogil=True, _nrt=False)
def _index_all(robots, eye, floor, scratch):
    for i in range(robots.x.shape[0]):
        K._texel_index(i, robots, eye, floor, scratch)


@numba.njit(cache=False, nogil=True, _nrt=False)
def _index_gather_all(robots, eye, floor, image, scratch):
    for i in range(robots.x.shape[0]):
        whole = K._texel_index(i, robots, eye, floor, scratch)
        K._gather(i, eye, floor, image, scratch, whole)


@numba.njit(cache=False, nogil=True, _nrt=False)
def _analytic_all(robots, eye, geom, image):
    for i in range(robots.x.shape[0]):
        K._analytic_rows(i, robots, eye, geom, image)


@numba.njit(cache=False, nogil=True, _nrt=False)
def _state_all(eye, image, state):
    for i in range(image.shape[0]):
        state[i] = K._line_state(i, eye, image)


def _ns_per_robot(fn, n: int, frames: int) -> float:
    fn()
    times = []
    for _ in range(5):
        t0 = time.thread_time()
        for _ in range(frames):
            fn()
        times.append((time.thread_time() - t0) / frames / n * 1e9)
    return statistics.median(times)


def _recorded(sim: Simulator, frames: int, rng) -> list[tuple[list[np.ndarray], np.ndarray]]:
    """The robots' state before each of ``frames`` frames of the Simulator at random actions
    (lost and truncated robots reset), with each frame's wheel speeds: each piece is timed from
    these states, so that the projection walks as far as the robots really move."""
    robots = sim._kargs[0]
    rec = []
    for _ in range(frames):
        a = rng.integers(0, 7, size=sim.n)
        rec.append(([x.copy() for x in robots], np.ascontiguousarray(sim.wheels[a])))
        f = sim.step(a)
        done = f.lost | f.truncated
        if done.any():
            sim.reset(done)
    return rec


def _in_situ(rec, robots, before, piece, n: int) -> float:
    """Median over 5 passes of ``piece(wheels)``'s CPU time per robot, each frame from its
    recorded state after ``before(wheels)`` (not timed)."""
    times = []
    for _ in range(6):
        total = 0.0
        for state, wheels in rec:
            for a, b in zip(robots, state, strict=True):
                a[...] = b
            before(wheels)
            t0 = time.thread_time()
            piece(wheels)
            total += time.thread_time() - t0
        times.append(total / len(rec) / n * 1e9)
    return statistics.median(times[1:])   # the first pass compiles and warms the caches


def jit_over(g: dict, fn, **jit):
    """``fn`` compiled by numba over the globals ``g`` (``_kernels``' own, with a variant's
    replacements): the helpers it calls are then the variant's. For the variant scripts."""
    return numba.njit(**jit)(types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__,
                                                fn.__closure__))


def variants_in_situ(variants: dict, rounds: int, n: int = 4096) -> None:
    """Pieces of a drivetrain against each other (``drive_variants_try.py``,
    ``lanes_variants_try.py``): each ``variants[name](wheels, robots, drive, lanes)`` must give
    the first one's bytes (every robot array after each of 200 recorded frames of race_city at
    random actions); then all are timed ``_in_situ`` in alternating order, ``rounds`` times,
    and each one's median ns per robot and the median of its rounds' speed against the first
    (above 1: faster) printed."""
    rng = np.random.default_rng(0)
    sim = Simulator(race_city(), n, SimConfig())
    sim._threads_ok = False
    sim.reset()
    for _ in range(20):
        sim.step(rng.integers(0, 7, size=n))
    rec = _recorded(sim, 200, rng)
    robots, drive = sim._kargs[0], sim._kargs[1]
    lanes = np.zeros(2 * K.LANE_ROW)   # room for a variant's rows after the lanes' own

    def after_each(fn) -> list[bytes]:
        out = []
        for state, wheels in rec:
            for a, b in zip(robots, state, strict=True):
                a[...] = b
            fn(wheels, robots, drive, lanes)
            out.append(b"".join(np.ascontiguousarray(a).tobytes() for a in robots))
        return out

    names = list(variants)
    want = after_each(variants[names[0]])
    for name in names[1:]:
        if after_each(variants[name]) != want:
            raise SystemExit(f"{name} does not give {names[0]}'s bytes")
    print(f"every variant gives {names[0]}'s bytes over {len(rec)} frames")
    times: dict = {name: [] for name in names}
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            fn = variants[name]
            times[name].append(_in_situ(rec, robots, lambda w: None,
                                        lambda w, fn=fn: fn(w, robots, drive, lanes), n))
    for name, t in times.items():
        speed = statistics.median(d / x for d, x in zip(times[names[0]], t))
        print(f"{name}: {statistics.median(t):.1f} ns per robot, {speed:.3f} x {names[0]}")


def _pieces(sim: Simulator, frames: int, rng) -> dict[str, float]:
    robots, drive, eye, floor, line = sim._kargs
    n = sim.n
    out = sim._out()
    scratch = sim._scratch[0]
    rec = _recorded(sim, frames, rng)

    def timed(piece, before=lambda w: None):
        return _in_situ(rec, robots, before, piece, n)

    lanes = sim._lanes[0]

    def driven(w):
        _drive_lanes(w, robots, drive, lanes)

    def moved(w):   # what a piece after the drivetrain starts from
        driven(w)
        _project_all(robots, line)

    res = {
        "drivetrain (the step's: LANES robots at a time where it can)": timed(driven),
        "drivetrain, robot by robot (15 sub-steps, merged arcs)": timed(
            lambda w: _drive_all(w, robots, drive)),
        "projection onto the line": timed(lambda w: _project_all(robots, line), driven),
    }
    if sim.analytic:   # the analytic renderer: its geometry (a K.Geom) in the floor's place
        res["camera: analytic rows (line state included)"] = timed(
            lambda w: _analytic_all(robots, eye, floor, out.image), moved)
    else:
        res["camera: pose -> texel index"] = timed(
            lambda w: _index_all(robots, eye, floor, scratch), moved)
        res["camera: index + texel gather"] = timed(
            lambda w: _index_gather_all(robots, eye, floor, out.image, scratch), moved)

        def seen(w):
            moved(w)
            _index_gather_all(robots, eye, floor, out.image, scratch)

        res["perception (line state)"] = timed(lambda w: _state_all(eye, out.image, out.state),
                                               seen)
    step = K.bind(sim.kernel("step"), 0, n, rec[0][1], *sim._kargs, True, out,
                  scratch, lanes, sim.rewards, 3500)
    res["compiled step, one thread"] = timed(
        lambda w: step(0, n, w, *sim._kargs, True, out, scratch, lanes, sim.rewards, 3500))
    return res


def _layers(n: int, frames: int, rng, cfg: SimConfig) -> dict[str, float]:
    sim = Simulator(race_city(), n, cfg)
    sim._threads_ok = False
    sim.reset()
    acts = [rng.integers(0, 7, size=n) for _ in range(16)]
    k = [0]

    def sim_step():
        f = sim.step(acts[k[0] % 16])
        k[0] += 1
        done = f.lost | f.truncated
        if done.any():
            sim.reset(done)

    res = {"Simulator.step + resets of lost robots, one thread": _ns_per_robot(sim_step, n, frames)}
    for fused, what in ((True, "fused"), (False, "general path")):
        env = LineFollowVectorEnv(n, sim_cfg=cfg)
        env.sim._threads_ok = False
        env._fused = fused      # the general path: what modes other than the defaults take
        env.reset(seed=0)

        def env_step(env=env):
            env.step(acts[k[0] % 16])
            k[0] += 1

        res[f"LineFollowVectorEnv.step (autoreset, {what}), one thread"] = _ns_per_robot(
            env_step, n, frames)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--renderer", choices=RENDERERS, default="texture")
    ap.add_argument("--trig", choices=TRIG, default=PhysicsConfig().trig)
    args = ap.parse_args()
    # The pieces below inline the module's helpers, which take ``_sincos`` from the module when
    # they compile (without the cache): wrap them in numba's njit (the simulator's kernels may
    # come from linefollow's own compiled modules, which never do), then point it at the chosen
    # sines.
    K._jit()
    K._sincos = K._sincos_portable if args.trig == "portable" else K._sincos_libm
    rng = np.random.default_rng(0)
    cfg = SimConfig(camera=CameraConfig(renderer=args.renderer),
                    physics=PhysicsConfig(trig=args.trig))
    sim = Simulator(race_city(), args.n, cfg)
    sim._threads_ok = False
    sim.reset()
    for _ in range(20):   # a moving fleet: wheels up to speed, commands in the pipeline
        sim.step(rng.integers(0, 7, size=args.n))
    res = _pieces(sim, args.frames, rng)
    res.update(_layers(args.n, args.frames, rng, cfg))
    print(f"N = {args.n}, {args.frames} frames, {args.renderer} renderer, {args.trig} sines, "
          f"load average {os.getloadavg()}")
    print("| piece | ns per robot and frame |\n|---|---:|")
    for what, ns in res.items():
        print(f"| {what} | {ns:.1f} |")


if __name__ == "__main__":
    main()
