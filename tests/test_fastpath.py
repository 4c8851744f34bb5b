"""The single env's fast path (one compiled call per step) gives what the general path gives."""

import gymnasium as gym
import numpy as np
import pytest

import linefollow  # noqa: F401  (registers the env)
from linefollow import _kernels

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
