"""The MuJoCo engine's rows of ``linefollow bench``: beside the core's, in the same run.

- one robot with its camera on one core (a child process pinned to one CPU, one numba thread):
  the real-time factor (simulated seconds per wall second) of each engine;
- N robots batched on two cores (MuJoCo: one thread per core over the robots' data; the core:
  numba's threads): robot-steps (camera frames) per second of each engine.

Each row alternates rounds of the two engines (``bench._alternating``). The robots are driven by
the hand controller at the default speed set (no line lost, no resets), so a round measures
stepping and the camera, which is what a drive or a learner pays.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

# Robots of the batched row, and MuJoCo's threads there (one per core of this machine's two).
BATCH_N = 8
BATCH_THREADS = 2
# Frames of one block of work (about 4.6 s simulated at 14 frames/s).
BLOCK = 64


def _drive_work(engine: str, n: int, threads: int = 1):
    """``work()``: BLOCK frames of n hand-driven robots on race_city; returns frames x robots."""
    import numpy as np

    from linefollow.config import SimConfig
    from linefollow.driving.hand import HandController
    from linefollow.engines import simulator
    from linefollow.world.perception import middle_rows
    from linefollow.world.track import race_city

    track = race_city()
    if engine == "mujoco":
        from linefollow.engines.mujoco.simulator import MujocoSimulator

        sim = MujocoSimulator(track, n, SimConfig(), max_steps=None, threads=threads)
    else:
        sim = simulator(track, n, SimConfig(), max_steps=None)
    hand = HandController()
    state = {"frame": sim.reset()}

    def work() -> int:
        frame = state["frame"]
        for _ in range(BLOCK):
            wheels = np.asarray(hand.wheels(middle_rows(frame.image)), dtype=np.float64)
            frame = sim.step_wheels(wheels.reshape(n, 2))
            if frame.lost.any():
                frame = sim.reset()
        state["frame"] = frame
        return BLOCK * n

    work()   # warm-up: numba's kernels, MuJoCo's model and GL context
    return work, sim


def _pair(alternating, n: int, seconds: float, repeats: int, threads: int,
          clock=time.perf_counter) -> dict:
    """``alternating``: ``bench._alternating`` (passed in: bench imports this module)."""
    mj, _ = _drive_work("mujoco", n, threads)
    core, _ = _drive_work("core", n)
    r = alternating(mj, core, seconds, repeats, clock)
    return {"mujoco": r["linefollow"], "core": r["cartpole"], "ratio": r["ratio"],
            "ratio_low": r["ratio_low"], "ratio_high": r["ratio_high"]}


def _child(spec_json: str, alternating) -> None:
    """The one-robot pair, pinned to one CPU, printed as JSON: timed on the process's CPU
    clock (every thread of it, Mesa's rasteriser's too), so that other jobs sharing the core
    do not count, and on the wall clock."""
    spec = json.loads(spec_json)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    t = (spec["seconds"], spec["repeats"], 1)
    cpu = _pair(alternating, 1, *t, clock=time.process_time)
    wall = _pair(alternating, 1, *t)
    print(json.dumps({**cpu, "wall": wall}))


def _one_core(seconds: float, repeats: int) -> dict:
    code = ("import sys, linefollow.tools.bench as b, linefollow.tools.bench_mujoco as m; "
            "m._child(sys.argv[1], b._alternating)")
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    spec = json.dumps({"seconds": seconds, "repeats": repeats})
    out = subprocess.run([sys.executable, "-c", code, spec], capture_output=True, text=True,
                         env=env, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark child failed: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(alternating, n: int, seconds: float, repeats: int) -> dict:
    """Both rows, or why they were skipped (no mujoco, no GL); ``alternating``:
    ``bench._alternating``."""
    from linefollow.common.errors import LinefollowError
    from linefollow.config import CameraConfig
    from linefollow.engines.mujoco.gl import mujoco_module

    try:
        mujoco_module()
        one = _one_core(seconds, repeats)
        batch = _pair(alternating, n, seconds, repeats, BATCH_THREADS)
    except (LinefollowError, RuntimeError) as exc:
        return {"skipped": str(exc)}
    rate = CameraConfig().rate
    return {"one_robot": {**one, "mujoco_real_time": one["mujoco"] / rate,
                          "core_real_time": one["core"] / rate},
            "batch": {"n": n, "threads": BATCH_THREADS, **batch}}


def lines(res: dict | None) -> str:
    """The rows as lines of ``bench``'s report."""
    from linefollow.config import CameraConfig

    if not res:
        return ""
    rate = CameraConfig().rate
    if "skipped" in res:
        return f"- MuJoCo engine: skipped ({res['skipped']})\n"
    one, b = res["one_robot"], res["batch"]
    wall = one["wall"]
    return (f"- MuJoCo engine, one robot with its camera, one core (CPU time): "
            f"{one['mujoco_real_time']:.1f} x real time ({one['mujoco']:.0f} frames/s); the "
            f"core's {one['core_real_time']:.0f} x ({one['core']:.0f} frames/s): MuJoCo / core "
            f"1/{1 / one['ratio']:.0f} (rounds 1/{1 / one['ratio_low']:.0f} to "
            f"1/{1 / one['ratio_high']:.0f}); on the wall clock {wall['mujoco'] / rate:.1f} x and "
            f"{wall['core'] / rate:.0f} x\n"
            f"- MuJoCo engine, {b['n']} robots batched ({b['threads']} threads): "
            f"{b['mujoco']:.0f} robot-steps/s; the core's {b['core']:.0f}: MuJoCo / core "
            f"1/{1 / b['ratio']:.0f} (rounds 1/{1 / b['ratio_low']:.0f} to "
            f"1/{1 / b['ratio_high']:.0f})\n")
