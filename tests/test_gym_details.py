"""Gymnasium details: max_episode_steps sets the step limit; keys for gymnasium.utils.play;
frames of even size (yuv420p video)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import linefollow  # noqa: F401  (registers the env)
from linefollow.learners.qlearning import train_qlearning
from linefollow.world.track import load_track


@pytest.fixture(scope="module")
def greedy():
    table = train_qlearning(load_track("race_city"), seed=0).table
    return lambda state: int(table.greedy(np.array([state]))[0])


def _episode_length(env, policy) -> tuple[int, bool, bool]:
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        n += 1
        if terminated or truncated:
            return n, terminated, truncated


@pytest.mark.parametrize("limit", [5000, 120])
def test_make_max_episode_steps_is_the_step_limit(greedy, limit):
    env = gym.make("linefollow/LineFollow-v0", obs="state", max_episode_steps=limit)
    assert _episode_length(env, greedy) == (limit, False, True)


def test_default_limit_and_explicit_max_steps(greedy):
    assert _episode_length(gym.make("linefollow/LineFollow-v0"), greedy) == (3500, False, True)
    env = gym.make("linefollow/LineFollow-v0", max_steps=70, max_episode_steps=5000)
    assert _episode_length(env, greedy) == (70, False, True)
    vec = gym.make_vec("linefollow/LineFollow-v0", num_envs=2,
                       vectorization_mode="vector_entry_point", max_episode_steps=5000)
    assert vec.unwrapped.sim.max_steps == 5000


def test_keys_to_action_for_play():
    from gymnasium.utils.play import PlayableGame  # noqa: F401  (the API the keys are for)

    env = gym.make("linefollow/LineFollow-v0", render_mode="rgb_array")
    keys = env.get_wrapper_attr("get_keys_to_action")()
    assert sorted(keys.values()) == list(range(7))
    assert keys[("w",)] == 3 and keys[("a",)] == 1 and keys[("d",)] == 5
    assert all(isinstance(k, str) and len(k) == 1 for combo in keys for k in combo)


@pytest.mark.parametrize("track", ["race_city", "race_city_inner", "random:3"])
def test_rendered_frames_have_even_sizes(track):
    env = gym.make("linefollow/LineFollow-v0", track=track, render_mode="rgb_array")
    env.reset(seed=0)
    h, w, _ = env.render().shape
    assert h % 2 == 0 and w % 2 == 0
