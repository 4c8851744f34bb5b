"""The single env's fast path (one compiled call per step) gives what the general path gives."""

import gymnasium as gym
import numpy as np
import pytest

import linefollow  # noqa: F401  (registers the env)
from linefollow.config import PhysicsConfig, SimConfig
from linefollow.engines.core import _kernels

needs_numba = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")


def _episode_log(fast: bool, steps: int, **kwargs):
    env = gym.make("linefollow/LineFollow-v0", max_episode_steps=400, **kwargs)
    inner = env.unwrapped
    if not fast:
        inner._fast = None
    out = [env.reset(seed=0)]
    acts = np.random.default_rng(0).integers(0, 7, size=steps)
    for t, a in enumerate(acts):
        r = env.step(int(a) if t % 2 else np.int64(a))   # both kinds of integer action
        out.append(r)
        if r[2] or r[3]:
            out.append(env.reset())
    return out, inner


@needs_numba
def test_fast_path_is_taken_and_gives_the_general_paths_results():
    fast, inner = _episode_log(True, 1500)
    general, _ = _episode_log(False, 1500)
    assert inner._fast is not None
    assert sum(len(x) == 2 for x in fast) > 5          # episodes ended (lost or truncated)
    assert len(fast) == len(general)
    for t, (a, b) in enumerate(zip(fast, general, strict=True)):
        assert repr(a) == repr(b), f"entry {t}: {a} != {b}"   # values and Python types


@needs_numba
@pytest.mark.parametrize("kwargs", [{"obs": "row"}, {"actions": "steer-speed"},
                                    {"reward": "progress"}, {"render_mode": "rgb_array"},
                                    {"backend": "numpy"}])
def test_other_modes_take_the_general_path(kwargs):
    env = gym.make("linefollow/LineFollow-v0", **kwargs)
    assert env.unwrapped._fast is None


@needs_numba
def test_fast_path_refuses_actions_outside_the_space():
    env = gym.make("linefollow/LineFollow-v0")
    env.reset(seed=0)
    for bad in (7, -1, True):
        with pytest.raises(ValueError):
            env.step(bad)


# -- the vector env: step and autoreset in one compiled call -------------------------------------


def _vector_log(fused: bool, n: int, steps: int, **kwargs):
    from linefollow.env.gym_env import LineFollowVectorEnv

    env = LineFollowVectorEnv(n, **kwargs)
    if not fused:
        env._fused = False
    out = [env.reset(seed=5)]
    rng = np.random.default_rng(2)
    for _ in range(steps):
        out.append(env.step(rng.integers(0, 7, size=n)))
    sim = env.sim
    out.append((sim.x, sim.y, sim.yaw, sim.progress, sim.odometer, sim.steps, sim.drivetrain.w,
                sim.drivetrain.buf, sim._seg))
    return out, env


def _same(a, b) -> bool:
    """Equal types, shapes, dtypes and bytes, through dicts and tuples."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@needs_numba
@pytest.mark.parametrize("n, kwargs", [(7, {}), (7, {"obs": "rows", "max_steps": 25}),
                                       (300, {"max_steps": 40}),
                                       (9, {"reward": "progress", "obs": "row"}),
                                       (300, {"obs": "rows", "start_lateral": 0.03,
                                              "start_yaw": 0.1, "max_steps": 30}),
                                       (8, {"random_start": True, "max_steps": 20})])
def test_vector_fused_step_gives_the_general_paths_results(n, kwargs):
    """Every observation, reward, flag and info, and the final poses and drivetrains, byte for
    byte; N = 300 takes the threaded kernel."""
    fused, env = _vector_log(True, n, 300, **kwargs)
    general, _ = _vector_log(False, n, 300, **kwargs)
    numpy_path, _ = _vector_log(True, n, 300, backend="numpy", **kwargs)
    assert env._fused
    ends = sum(int(s[2].sum() + s[3].sum()) for s in fused[1:-1])
    assert ends > n                                   # many autoresets happened
    for t, (a, b, c) in enumerate(zip(fused, general, numpy_path, strict=True)):
        assert _same(a, b), f"entry {t}: the fused step differs from the general path"
        assert _same(a, c), f"entry {t}: the fused step differs from the numpy backend"


@needs_numba
@pytest.mark.parametrize("kwargs", [{"actions": "steer-speed"}, {"actions": "wheels"},
                                    {"render_mode": "rgb_array"}, {"backend": "numpy"},
                                    {"sim_cfg": SimConfig(physics=PhysicsConfig(sensor_noise=2.0))}])
def test_other_vector_modes_take_the_general_path(kwargs):
    from linefollow.env.gym_env import LineFollowVectorEnv

    assert LineFollowVectorEnv(3)._fused
    assert not LineFollowVectorEnv(3, **kwargs)._fused
