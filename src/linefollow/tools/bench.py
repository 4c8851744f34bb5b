"""``linefollow bench``: steps per second, reset time, training wall time and memory, side by side
with Gymnasium's CartPole on the same machine, in one run.

Every row times our env and its CartPole peer in ``--repeats`` alternating rounds (which goes
first alternates too), each side at least ``--seconds`` a round, after a warm-up (numba's
compiled kernels come from its on-disk cache; a first-ever run compiles them in the warm-up).
A row reports the median rate of each side and the median of the rounds' ratios with their
range: on a machine whose speed drifts (other jobs, a shared host) both sides of a round see
the same machine. Actions are drawn uniformly at random beforehand, so episodes end often and
resets (autoresets in the vector envs) are part of what is timed, as in RL training. The
one-core row runs in a child process with one numba thread; the peak resident memory (VmHWM) of
each vector env at N = ``--memory-n`` is measured in a child process of its own.

Nothing heavy is imported at module level: ``linefollow --help`` imports this module.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time

from linefollow.argtypes import float_in, int_in, out_path

ENV_ID = "linefollow/LineFollow-v0"
CARTPOLE_ID = "CartPole-v1"
DEFAULT_SIZES = (64, 1024, 4096)
MEMORY_N = 4096


# The largest vector env a benchmark builds (its arrays grow with N; 4096 is the largest default).
MAX_N = 65536


def add_parser(sub, name: str, help_text: str) -> None:
    p = sub.add_parser(name, help=help_text, description=__doc__.split("\n\n")[0])
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--sizes", default=",".join(map(str, DEFAULT_SIZES)), metavar="N,N,...",
                   help="vector env sizes (default: 64,1024,4096)")
    p.add_argument("--seconds", type=float_in(0.0, 3600.0, lo_open=True), default=0.3, metavar="S",
                   help="minimum duration of one side of a round (default: 0.3)")
    p.add_argument("--repeats", type=int_in(1, 100), default=5, metavar="K",
                   help="alternating rounds per row, ours and CartPole's; medians are reported "
                        "(default: 5)")
    p.add_argument("--episodes", type=int_in(1, 10**6), default=2000, metavar="E",
                   help="Q-learning episodes on race_city for the training time (default: 2000)")
    p.add_argument("--memory-n", type=int_in(0, MAX_N), default=MEMORY_N, metavar="N",
                   help="vector env size whose peak memory is measured in a child process "
                        "(default: 4096; 0 = skip)")
    p.add_argument("--sync-n", type=int_in(0, MAX_N), default=64, metavar="N",
                   help="size of the SyncVectorEnv comparison (default: 64; 0 = skip)")
    p.add_argument("--sb3-n", type=int_in(0, MAX_N), default=1024, metavar="N",
                   help="envs of the SB3 PPO comparison, native vector env vs DummyVecEnv "
                        "(default: 1024; 0 = skip; needs the sb3 extra)")
    p.add_argument("--no-ideal", action="store_true",
                   help="skip the rows with the purely kinematic robot (PhysicsConfig.ideal())")
    p.add_argument("--no-libm", action="store_true",
                   help="skip the rows with libm's sines (PhysicsConfig(trig='libm'))")
    p.add_argument("--mujoco-n", type=int_in(0, 4096), default=8, metavar="N",
                   help="robots of the MuJoCo engine's batched row, beside the core's (default: "
                        "8; 0 = skip the MuJoCo rows; needs the mujoco extra)")
    p.add_argument("--no-busy", action="store_true",
                   help="skip the rows beside a busy process (the largest size on two cores and "
                        "on one, with a process spinning on a core beside them)")
    p.add_argument("--no-ros", action="store_true",
                   help="skip the ROS latency (image to Twist through a real ROS master)")
    p.add_argument("--no-commands", action="store_true",
                   help="skip the commands' wall times (train, drive, compare, --help)")
    p.add_argument("--out", type=out_path, default=None, metavar="FILE",
                   help="also write the JSON results to this file")
    p.set_defaults(run=run)


# -- timing ------------------------------------------------------------------------------------


def _timed_once(fn, seconds: float, clock=time.perf_counter) -> float:
    """Rate of ``fn()`` (which does some work and returns how many steps it took) over at
    least ``seconds`` of ``clock`` (wall time; ``time.thread_time`` counts the thread's CPU)."""
    steps = 0
    t0 = clock()
    while True:
        steps += fn()
        dt = clock() - t0
        if dt >= seconds:
            return steps / dt


def _timed(fn, seconds: float, repeats: int) -> float:
    """Median rate of ``fn()`` over ``repeats`` runs of at least ``seconds``."""
    return statistics.median(_timed_once(fn, seconds) for _ in range(max(1, repeats)))


def _alternating(ours, theirs, seconds: float, repeats: int, clock=time.perf_counter) -> dict:
    """Our work and the peer's in alternating rounds: the median rate of each, and the median,
    lowest and highest of the rounds' ratios (ours / theirs)."""
    a, b = [], []
    for k in range(max(1, repeats)):
        if k % 2 == 0:
            a.append(_timed_once(ours, seconds, clock))
            b.append(_timed_once(theirs, seconds, clock))
        else:
            b.append(_timed_once(theirs, seconds, clock))
            a.append(_timed_once(ours, seconds, clock))
    ratios = [x / y for x, y in zip(a, b, strict=True)]
    return {"linefollow": statistics.median(a), "cartpole": statistics.median(b),
            "ratio": statistics.median(ratios), "ratio_low": min(ratios),
            "ratio_high": max(ratios)}


def _median_time(fn, count: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean duration of ``count`` calls of ``fn`` [s]."""
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        for _ in range(count):
            fn()
        times.append((time.perf_counter() - t0) / count)
    return statistics.median(times)


def _single_env_work(env_id: str, **kwargs):
    """(work, env): blocks of 1024 steps of one env through ``gymnasium.make`` (its default
    wrappers), warmed up."""
    import gymnasium as gym
    import numpy as np

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, env.action_space.n, size=4096).tolist()
    block = 1024

    def work() -> int:
        for a in actions[:block]:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        actions.append(actions.pop(0))  # not the same block every time
        return block

    work()
    return work, env


def _vector_env(env_id: str, n: int, mode: str = "vector_entry_point", **kwargs):
    import gymnasium as gym

    return gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kwargs)


def _vector_env_work(env_id: str, n: int, mode: str = "vector_entry_point", **kwargs):
    """(work, envs): ``_stepping`` of a new vector env of ``env_id``."""
    envs = _vector_env(env_id, n, mode, **kwargs)
    return _stepping(envs, n), envs


def _stepping(envs, n: int):
    """Blocks of steps of the vector env ``envs`` (N = n) with random actions and autoreset,
    counted in env-steps (steps x N), after a reset and a warm-up block."""
    import numpy as np

    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    batches = [rng.integers(0, envs.single_action_space.n, size=n) for _ in range(16)]
    block = max(1, min(256, 200_000 // n))
    k = [0]

    def work() -> int:
        for _ in range(block):
            envs.step(batches[k[0] % len(batches)])
            k[0] += 1
        return block * n

    work()
    return work


def _sim_work(n: int, ideal: bool = False):
    """(work, None): blocks of steps of the bare ``Simulator`` core, lost robots reset each step,
    counted in robot-steps, warmed up."""
    import numpy as np

    from linefollow.config import PhysicsConfig, SimConfig
    from linefollow.engines.core.simulator import Simulator
    from linefollow.world.track import race_city

    cfg = SimConfig(physics=PhysicsConfig.ideal()) if ideal else SimConfig()
    sim = Simulator(race_city(), n, cfg)
    sim.reset()
    rng = np.random.default_rng(0)
    batches = [rng.integers(0, 7, size=n) for _ in range(16)]
    block = max(1, min(256, 200_000 // n))
    k = [0]

    def work() -> int:
        for _ in range(block):
            f = sim.step(batches[k[0] % len(batches)])
            k[0] += 1
            done = f.lost | f.truncated
            if done.any():
                sim.reset(done)
        return block * n

    work()
    return work, None


def _pair(ours: tuple, theirs: tuple, t: tuple) -> dict:
    """``_alternating`` of two (work, env) pairs built by the ``_*_work`` functions, then both
    envs closed."""
    try:
        return _alternating(ours[0], theirs[0], *t)
    finally:
        for _, env in (ours, theirs):
            if env is not None:
                env.close()


def _renderer_kwargs(renderer: str | None, trig: str | None = None) -> dict:
    """gym.make keyword arguments for our env with the camera's ``renderer`` and the sines of
    ``trig`` (PhysicsConfig.trig; None: the defaults)."""
    if renderer is None and trig is None:
        return {}
    from linefollow.config import CameraConfig, PhysicsConfig, SimConfig

    physics = PhysicsConfig() if trig is None else PhysicsConfig(trig=trig)
    return {"sim_cfg": SimConfig(camera=CameraConfig(renderer=renderer or "texture"),
                                 physics=physics)}


def _ideal_kwargs() -> dict:
    from linefollow.config import PhysicsConfig, SimConfig

    return {"sim_cfg": SimConfig(physics=PhysicsConfig.ideal())}


# -- the child process that measures peak memory ------------------------------------------------


def _proc_status_mb(key: str) -> float | None:
    """A memory line of /proc/self/status ("VmHWM", "VmRSS") in MB; None off Linux."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def _vm_hwm_mb() -> float | None:
    peak = _proc_status_mb("VmHWM")
    if peak is not None:
        return peak
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def _vm_rss_mb() -> float | None:
    return _proc_status_mb("VmRSS")


def _child(spec_json: str) -> None:
    """One vector-env benchmark in a subprocess, printed as JSON: with ``pair``, our env against
    CartPoleVectorEnv in alternating rounds (the one-core row); else the peak memory of one env
    (``env``) after stepping it."""
    spec = json.loads(spec_json)
    import gymnasium  # noqa: F401  (the baseline includes the imports)
    import numpy  # noqa: F401

    if spec["env"] == ENV_ID:
        import linefollow  # noqa: F401  (registers the env)
        from linefollow.engines.core import simulator as sim  # noqa: F401
    base = _vm_rss_mb()
    t = (spec["seconds"], spec["repeats"])
    if spec.get("pair"):
        ours = _vector_env_work(ENV_ID, spec["n"], **_renderer_kwargs(spec.get("renderer"),
                                                                      spec.get("trig")))
        res = _pair(ours, _vector_env_work(CARTPOLE_ID, spec["n"]), t)
    else:
        work, envs = _vector_env_work(spec["env"], spec["n"])
        res = {"rate": _timed(work, *t)}
        envs.close()
    res.update(peak_rss_mb=_vm_hwm_mb(), baseline_rss_mb=base)
    print(json.dumps(res))


def _in_child(env_id: str, n: int, seconds: float, repeats: int, pair: bool = False,
              one_core: bool = False, renderer: str | None = None,
              trig: str | None = None) -> dict:
    """``_child`` in a fresh process; ``one_core``: with one numba thread (NUMBA_NUM_THREADS=1);
    ``renderer``, ``trig``: our env's camera renderer and sines in the pair (None: the
    defaults)."""
    spec = json.dumps({"env": env_id, "n": n, "seconds": seconds, "repeats": repeats,
                       "pair": pair, "renderer": renderer, "trig": trig})
    code = "import sys, linefollow.tools.bench as b; b._child(sys.argv[1])"
    env = dict(os.environ)
    if one_core:
        env["NUMBA_NUM_THREADS"] = "1"
    out = subprocess.run([sys.executable, "-c", code, spec], capture_output=True, text=True,
                         env=env, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark child failed: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- the run ------------------------------------------------------------------------------------


def _versions() -> dict:
    import gymnasium
    import numpy

    from linefollow import __version__
    from linefollow.engines.core import _kernels

    v = {"linefollow": __version__, "python": platform.python_version(),
         "numpy": numpy.__version__, "gymnasium": gymnasium.__version__}
    if _kernels.AVAILABLE:
        import numba

        v["numba"] = numba.__version__
    return v


def _load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


ONE_CORE = "native vector env, one core"
BUSY = "native vector env, beside a busy process"
BUSY_ONE_CORE = "native vector env, one core, beside a busy process"
BUSY_NOTE = "one process spinning beside it"
ANALYTIC = "native vector env, analytic renderer"
LIBM = "native vector env, libm sines"


def measure(sizes=DEFAULT_SIZES, seconds: float = 0.3, repeats: int = 5, episodes: int = 2000,
            memory_n: int = MEMORY_N, ideal: bool = True, log=None, sync_n: int = 64,
            ros: bool = True, sb3_n: int = 0, libm: bool = True, commands: bool = False,
            mujoco_n: int = 0, busy: bool = True) -> dict:
    """Every benchmark; returns a JSON-able dict (``rows``, ``reset``, ``training``, ``memory``)."""
    import gymnasium as gym

    import linefollow  # noqa: F401  (registers linefollow/LineFollow-v0)

    if ENV_ID not in gym.registry:
        raise RuntimeError(f"{ENV_ID} is not registered (linefollow.env.gym_env missing?)")
    say = log or (lambda msg: None)
    res = _header(seconds, repeats)
    row = _row_adder(res["rows"], say)
    t = (seconds, repeats)
    _single_env_rows(row, t, ideal, sync_n, say)
    say("native vector envs ...")
    for n in sizes:
        row("native vector env", n, _pair(_vector_env_work(ENV_ID, n),
                                          _vector_env_work(CARTPOLE_ID, n), t))
    say("native vector env on one core (NUMBA_NUM_THREADS=1) ...")
    n = max(sizes)
    row(ONE_CORE, n, _in_child(ENV_ID, n, seconds, repeats, pair=True, one_core=True),
        "NUMBA_NUM_THREADS=1")
    if busy:
        say("native vector env beside a busy process, two cores and one ...")
        _busy_rows(row, n, t)
    say("native vector env with the analytic renderer, two cores and one ...")
    _configured_rows(row, n, t, ANALYTIC, "analytic")
    if libm:
        say("... and the texture with libm's sines and cosines (the default until 2026-12-22) ...")
        _configured_rows(row, n, t, LIBM, "texture", "libm")
    if ideal:
        for n in sizes:
            row("native vector env, kinematic robot", n,
                _pair(_vector_env_work(ENV_ID, n, **_ideal_kwargs()),
                      _vector_env_work(CARTPOLE_ID, n), t), "PhysicsConfig.ideal()")
    say("simulator core ...")
    for n in sizes:
        row("Simulator core (no env layer)", n,
            _pair(_sim_work(n), _vector_env_work(CARTPOLE_ID, n), t), "default PhysicsConfig")
    if memory_n:
        say(f"peak memory, N = {memory_n} ...")
        res["memory"] = _memory(memory_n, (min(seconds, 0.2), 1))
    say("reset ...")
    res["reset"] = _reset_times(repeats, max(sizes))
    say(f"Q-learning, {episodes} episodes ...")
    res["training"] = _training_time(episodes)
    if sb3_n:
        say(f"SB3 PPO, N = {sb3_n}: native vector env, then DummyVecEnv ...")
        res["sb3_ppo"] = _sb3_ppo(sb3_n)
    if mujoco_n:
        from linefollow.tools import bench_mujoco

        say(f"MuJoCo engine beside the core: one robot on one core, {mujoco_n} batched ...")
        res["mujoco"] = bench_mujoco.measure(_alternating, mujoco_n, seconds, repeats)
    if ros:
        say("ROS latency, 600 frames at 60 Hz ...")
        res["ros_latency"] = _ros_latency()
    if commands:
        from linefollow.tools.command_times import command_times

        say("commands: train, drive, compare, --help, each best of 3 ...")
        res["commands"] = command_times()
    res["load_after"] = _load()
    return res


def _header(seconds: float, repeats: int) -> dict:
    """The run's command, machine, versions and load, and an empty list of rows."""
    from linefollow.engines.core import _kernels
    from linefollow.tools.command_times import cpu

    command = "linefollow bench " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["bench"] else ""
    return {"command": command,
            "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                        "processor": platform.processor() or platform.machine(), "cpu": cpu()},
            "versions": _versions(), "load_before": _load(),
            "backend": "numba" if _kernels.AVAILABLE else "numpy",
            "seconds": seconds, "repeats": repeats, "rows": []}


def _row_adder(rows: list, say):
    """``row(what, n, pair, note)``: one result of ``_alternating`` (rates, ratio and its range
    over the rounds), logged."""
    def row(what: str, n: int, pair: dict, note: str = "") -> None:
        r = {"what": what, "n": n, "note": note, **{k: pair[k] for k in PAIR_KEYS}}
        rows.append(r)
        say(f"  {what} N={n}: linefollow {_rate(r['linefollow'])}, CartPole "
            f"{_rate(r['cartpole'])}, ratio {_ratio(r['ratio'])}")

    return row


PAIR_KEYS = ("linefollow", "cartpole", "ratio", "ratio_low", "ratio_high")


def _configured_rows(row, n: int, t: tuple, what: str, renderer: str,
                     trig: str | None = None) -> None:
    """Rows ``what`` and ``what``, one core (a child process): our env with the camera's
    ``renderer`` and the sines of ``trig`` (None: the default) against CartPoleVectorEnv."""
    note = f"CameraConfig(renderer={renderer!r})" + (
        f", PhysicsConfig(trig={trig!r})" if trig else "")
    row(what, n, _pair(_vector_env_work(ENV_ID, n, **_renderer_kwargs(renderer, trig)),
                       _vector_env_work(CARTPOLE_ID, n), t), note)
    row(what + ", one core", n, _in_child(ENV_ID, n, *t, pair=True, one_core=True,
                                          renderer=renderer, trig=trig),
        "NUMBA_NUM_THREADS=1, " + note)


def _busy_rows(row, n: int, t: tuple) -> None:
    """The default vector env at N = n against CartPoleVectorEnv, on two cores and on one, with
    one busy process on the machine for both rows."""
    from linefollow.tools.neighbour import busy_neighbour

    with busy_neighbour():
        row(BUSY, n, _pair(_vector_env_work(ENV_ID, n), _vector_env_work(CARTPOLE_ID, n), t),
            BUSY_NOTE)
        row(BUSY_ONE_CORE, n, _in_child(ENV_ID, n, *t, pair=True, one_core=True),
            "NUMBA_NUM_THREADS=1, " + BUSY_NOTE)


def _single_env_rows(row, t: tuple, ideal: bool, sync_n: int, say) -> None:
    """One env through ``gymnasium.make`` (also the kinematic robot), and SyncVectorEnv."""
    say("one env through gymnasium.make ...")
    row("gymnasium.make (default wrappers)", 1,
        _pair(_single_env_work(ENV_ID), _single_env_work(CARTPOLE_ID), t))
    if ideal:
        row("gymnasium.make, kinematic robot", 1,
            _pair(_single_env_work(ENV_ID, **_ideal_kwargs()), _single_env_work(CARTPOLE_ID), t),
            "PhysicsConfig.ideal()")
    if sync_n:
        say("SyncVectorEnv ...")
        row("SyncVectorEnv", sync_n, _pair(_vector_env_work(ENV_ID, sync_n, mode="sync"),
                                           _vector_env_work(CARTPOLE_ID, sync_n, mode="sync"), t))


def _memory(n: int, t: tuple) -> dict:
    """Peak memory of each vector env at N = n, each stepped in a child process of its own."""
    child = _in_child(ENV_ID, n, *t)
    cp_child = _in_child(CARTPOLE_ID, n, *t)
    return {"n": n, "linefollow_peak_rss_mb": child["peak_rss_mb"],
            "linefollow_baseline_rss_mb": child["baseline_rss_mb"],
            "cartpole_peak_rss_mb": cp_child["peak_rss_mb"],
            "cartpole_baseline_rss_mb": cp_child["baseline_rss_mb"]}


def _reset_times(repeats: int, n: int) -> dict:
    import gymnasium as gym

    t0 = time.perf_counter()
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    first = time.perf_counter() - t0
    ours = _median_time(env.reset, 200, repeats)
    cp_env = gym.make(CARTPOLE_ID)
    cp_env.reset(seed=0)
    cp = _median_time(cp_env.reset, 200, repeats)
    envs = _vector_env(ENV_ID, n)
    envs.reset(seed=0)
    vec = _median_time(envs.reset, 5, repeats)
    return {"linefollow_ms": ours * 1e3, "cartpole_ms": cp * 1e3,
            "make_and_first_reset_ms": first * 1e3,
            "vector_reset_all_ms": vec * 1e3, "vector_n": n}


def _training_time(episodes: int) -> dict:
    from linefollow.config import QLearningConfig
    from linefollow.learners.qlearning import train_qlearning
    from linefollow.world.track import race_city

    track = race_city()
    t0 = time.perf_counter()
    result = train_qlearning(track, QLearningConfig(episodes=episodes), seed=0)
    total = time.perf_counter() - t0
    rec = result.records()
    return {"episodes": rec["episodes"], "steps": rec["steps"],
            "learning_time_s": result.wall_time_s, "call_time_s": total,
            "simulated_time_s": rec["simulated_time_s"], "original_s": 71 * 60}


def _sb3_ppo(n: int) -> dict:
    """SB3 PPO learning on the native vector env and on DummyVecEnv (sb3.ppo_rates)."""
    from linefollow.common.errors import LinefollowError

    try:
        from linefollow.learners.sb3 import ppo_rates
    except LinefollowError as exc:
        return {"skipped": str(exc)}
    return ppo_rates(num_envs=n)


def _ros_latency() -> dict:
    """Image -> Twist latency of ``linefollow ros drive`` (its own master and node processes)."""
    from linefollow.common.errors import LinefollowError

    try:
        from linefollow.ros.latency import run as latency_run

        return latency_run(frames=600, rate_hz=60)
    except (LinefollowError, RuntimeError, OSError) as exc:
        return {"skipped": str(exc).splitlines()[0]}


# -- output -------------------------------------------------------------------------------------


def _rate(r: float | None) -> str:
    if r is None:
        return "-"
    if r >= 1e6:
        return f"{r / 1e6:.2f} M"
    if r >= 1e3:
        return f"{r / 1e3:.1f} k"
    return f"{r:.0f}"


def _ratio(r: float | None) -> str:
    if r is None:
        return "-"
    return f"{r:.2f}x" if r >= 1 else f"1/{1 / r:.1f}"


def table(res: dict) -> str:
    """The results as a Markdown table plus reset, training and memory lines."""
    lines = ["| benchmark | N | linefollow steps/s | CartPole steps/s | linefollow / CartPole "
             "(rounds: lowest to highest) |",
             "|---|---:|---:|---:|---:|"]
    for r in res["rows"]:
        ratio = _ratio(r["ratio"])
        if r.get("ratio_low") is not None:
            ratio += f" ({_ratio(r['ratio_low'])} to {_ratio(r['ratio_high'])})"
        what = r["what"] + (f" ({r['note']})" if r["note"] else "")
        lines.append(f"| {what} | {r['n']} | {_rate(r['linefollow'])} | {_rate(r['cartpole'])} "
                     f"| {ratio} |")
    out = "\n".join(lines) + "\n\n"
    rs = res.get("reset")
    if rs:
        out += (f"- reset (gymnasium.make env): {rs['linefollow_ms']:.3f} ms "
                f"(CartPole {rs['cartpole_ms']:.3f} ms); make + first reset "
                f"{rs['make_and_first_reset_ms']:.0f} ms; reset of all {rs['vector_n']} robots "
                f"of a vector env {rs['vector_reset_all_ms']:.2f} ms\n")
    tr = res.get("training")
    if tr:
        out += (f"- Q-learning on race_city, {tr['episodes']} episodes ({tr['steps']} steps, "
                f"{tr['simulated_time_s'] / 60:.0f} min simulated): {tr['learning_time_s']:.2f} s "
                f"learning, {tr['call_time_s']:.2f} s with setup (the original: 71 min)\n")
    mem = res.get("memory")
    if mem:
        out += (f"- peak resident memory, vector env N = {mem['n']} benchmark process: "
                f"{mem['linefollow_peak_rss_mb']:.0f} MB (after imports "
                f"{mem['linefollow_baseline_rss_mb']:.0f} MB); CartPoleVectorEnv "
                f"{mem['cartpole_peak_rss_mb']:.0f} MB (after imports "
                f"{mem['cartpole_baseline_rss_mb']:.0f} MB)\n")
    out += _ppo_line(res.get("sb3_ppo"))
    if res.get("commands"):
        from linefollow.tools.command_times import lines

        out += lines(res["commands"])
    if res.get("mujoco"):
        from linefollow.tools.bench_mujoco import lines

        out += lines(res["mujoco"])
    lat = res.get("ros_latency")
    if lat and "skipped" in lat:
        out += f"- ROS latency: skipped ({lat['skipped']})\n"
    elif lat:
        out += (f"- ROS 1 `linefollow ros drive`, {lat.get('frames', 600)} frames at 60 Hz: image "
                f"publish to Twist received median {lat['median_ms']:.2f} ms, p99 "
                f"{lat['p99_ms']:.2f} ms; inside the node (callback to publish) median "
                f"{lat['node_median_ms']:.2f} ms, p99 {lat['node_p99_ms']:.2f} ms\n")
    v = res["versions"]
    out += (f"- machine: {res['machine']['cpus']} CPUs, {res['machine']['processor']}"
            f"{_cpu_text(res['machine'].get('cpu'))}; load "
            f"average before {res['load_before']}, after {res.get('load_after')}; backend "
            f"{res['backend']}; " + ", ".join(f"{k} {x}" for k, x in v.items()) + "\n")
    return out


def _cpu_text(c: dict | None) -> str:
    if not c or not c.get("model"):
        return ""
    wide = {True: "with AVX-512", False: "without AVX-512", None: "AVX-512 unknown"}[c["avx512"]]
    return f", {c['model']} {wide}"


def _ppo_line(ppo: dict | None) -> str:
    if not ppo:
        return ""
    if "skipped" in ppo:
        return f"- SB3 PPO: skipped ({ppo['skipped']})\n"
    kw = ppo["ppo"]
    setup = ", ".join(f"{k} {v}" for k, v in {**kw, **kw.get("policy_kwargs", {})}.items()
                      if k != "policy_kwargs")      # net_arch [] beside the rest
    rounds = ppo.get("rounds", 1)
    return (f"- SB3 PPO (\"MlpPolicy\", obs=\"state\", {setup}, one torch thread), "
            f"N = {ppo['num_envs']}, {ppo['timesteps']} steps, median of {rounds} alternating "
            f"rounds: native vector env (linefollow.learners.sb3.make_vec) "
            f"{_rate(ppo['native_steps_per_s'])} steps/s, DummyVecEnv "
            f"{_rate(ppo['dummy_steps_per_s'])} steps/s: {ppo['ratio']:.1f} x"
            + (" (round by round: " + ", ".join(f"{r:.1f}" for r in ppo["round_ratios"]) + " x)"
               if ppo.get("round_ratios") else "") + "\n")


def run(args) -> int:
    from linefollow.common.errors import LinefollowError

    try:
        sizes = tuple(int(s) for s in str(args.sizes).split(",") if s.strip())
    except ValueError:
        raise LinefollowError(f"--sizes must be a comma list of numbers, not {args.sizes!r}") from None
    if not sizes or min(sizes) < 1 or max(sizes) > MAX_N:
        raise LinefollowError(f"--sizes needs at least one size, each in [1, {MAX_N}]")
    if args.out:   # before the benchmarks: a folder or an unwritable place costs nothing
        from linefollow.records.rundir import check_file

        check_file(args.out)
    from linefollow.common.progress import Progress

    # every stage's line on stderr (--json too: its stdout stays JSON), and between two lines
    # a heartbeat with the stage and the time spent
    bar = Progress(0, "bench")

    def log(msg: str) -> None:
        bar.say(msg, sys.stderr)
        bar.update(0, msg.strip(" ."))

    try:
        res = measure(sizes, args.seconds, args.repeats, args.episodes, args.memory_n,
                      ideal=not args.no_ideal, log=log, sync_n=args.sync_n, ros=not args.no_ros,
                      sb3_n=args.sb3_n, libm=not args.no_libm,
                      commands=not args.no_commands, mujoco_n=args.mujoco_n,
                      busy=not args.no_busy)
    finally:
        bar.close()
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(res, fh, indent=2)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(table(res), end="")
    return 0
