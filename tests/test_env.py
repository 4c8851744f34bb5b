"""The Gymnasium environments: registration, checkers, vector == N single envs, rendering."""

import importlib.util
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

import linefollow  # noqa: F401  (registers the env)
from linefollow.env.gym_env import LineFollowEnv, LineFollowVectorEnv

ENV_ID = "linefollow/LineFollow-v0"
OBS_MODES = ["state", "row", "rows"]
HAVE_PYGAME = importlib.util.find_spec("pygame") is not None


def follow(obs):
    """A crude line follower on the line state: steer towards it (state i -> action i)."""
    return int(obs) if int(obs) < 7 else 3


@pytest.mark.parametrize("obs", OBS_MODES)
def test_gymnasium_checker_passes_without_warnings(obs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, obs=obs, k=3)
        # The "human" mode needs pygame (optional); rgb_array is checked below either way.
        check_env(env.unwrapped, skip_render_check=not HAVE_PYGAME)
        env_rgb = gym.make(ENV_ID, obs=obs, render_mode="rgb_array")
        env_rgb.reset(seed=0)
        env_render_passive_checker(env_rgb.unwrapped)
        env.close()
        env_rgb.close()


@pytest.mark.parametrize("obs", OBS_MODES)
def test_sb3_checker_passes_without_warnings(obs):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(gym.make(ENV_ID, obs=obs), warn=True)


def test_spaces_and_metadata():
    env = gym.make(ENV_ID, obs="rows", k=3)
    assert env.action_space == gym.spaces.Discrete(7)
    assert env.observation_space.shape == (3 * 50 * 3,) and env.observation_space.dtype == np.uint8
    assert gym.make(ENV_ID).observation_space == gym.spaces.Discrete(8)
    assert gym.make(ENV_ID, obs="row").observation_space.shape == (150,)
    assert env.metadata["render_fps"] == 14
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"}
    for section in ("Action Space", "Observation Space", "Rewards", "Starting State",
                    "Episode End", "Args"):
        assert section in LineFollowEnv.__doc__


def test_rows_stack_the_last_k_rows_and_reset_fills_them():
    env = gym.make(ENV_ID, obs="rows", k=3)
    obs, info = env.reset(seed=0)
    rows = obs.reshape(3, 50, 3)
    assert (rows == rows[:1]).all()                 # all k rows are the first frame
    assert (rows[..., 0] == rows[..., 1]).all()     # grey camera: R = G = B
    assert sorted(info) == ["cross_track", "laps", "progress"]
    assert info["progress"] == 0.0 and info["laps"] == 0
    start = env.unwrapped.track.start_poses[0]   # the cross-track of the start pose, from the map
    _, expected, _ = env.unwrapped.track.line.project(np.array([start.x, start.y]))
    assert info["cross_track"] == pytest.approx(float(expected), abs=1e-6)
    prev = rows
    for a in (0, 0, 6):
        obs, *_ = env.step(a)
        rows = obs.reshape(3, 50, 3)
        assert (rows[:2] == prev[1:]).all()         # oldest first, shifted by one
        prev = rows
    single = gym.make(ENV_ID, obs="row")
    single.reset(seed=0)
    for a in (0, 0, 6):
        row, *_ = single.step(a)
    assert (row == rows[-1].ravel()).all()


def test_reward_termination_truncation_and_info():
    env = gym.make(ENV_ID, max_steps=40)
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, r, term, trunc, info = env.step(follow(obs))
        n += 1
        assert r in (0.0, -1.0, -2.0, -3.0)
        if term or trunc:
            break
    assert trunc and not term and n == 40
    assert 1.5 < info["progress"] < 2.0          # 40 frames at 0.6 m/s and 14 Hz = 1.71 m
    assert info["laps"] == 0 and abs(info["cross_track"]) < 0.1
    # driving straight into the first hairpin loses the line: -1000, terminated
    env.reset()
    for _ in range(500):
        obs, r, term, trunc, info = env.step(3)
        if term:
            break
    assert term and not trunc and r == -1000.0 and obs == 7


def test_seeded_resets_are_reproducible_and_random_start_uses_the_seed():
    kw = dict(random_start=True, start_lateral=0.05, start_yaw=0.1, obs="rows")
    a, b = gym.make(ENV_ID, **kw), gym.make(ENV_ID, **kw)
    starts = []
    for seed in (3, 3, 4):
        oa, ia = a.reset(seed=seed)
        ob, ib = b.reset(seed=seed)
        assert (oa == ob).all() and ia == ib
        starts.append((a.unwrapped.sim.x[0], a.unwrapped.sim.y[0], a.unwrapped.sim.yaw[0]))
    assert starts[0] == starts[1] and starts[0] != starts[2]
    # without randomness the start is the track's first start pose
    env = gym.make(ENV_ID)
    env.reset(seed=1)
    p = env.unwrapped.track.start_poses[0]
    assert (env.unwrapped.sim.x[0], env.unwrapped.sim.y[0]) == (p.x, p.y)
    env.reset(options={"pose": (p.x, p.y + 0.02, 0.05)})
    assert env.unwrapped.sim.yaw[0] == 0.05


def _run_both(obs, n, steps, seed, policy_seed, **kw):
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", obs=obs, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(ENV_ID, obs=obs, **kw) for _ in range(n)])
    assert isinstance(vec.unwrapped, LineFollowVectorEnv)
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert vec.observation_space == sync.observation_space
    assert vec.single_observation_space == sync.single_observation_space
    assert vec.action_space == sync.action_space
    rng = np.random.default_rng(policy_seed)
    ov, iv = vec.reset(seed=seed)
    os_, is_ = sync.reset(seed=seed)
    results = []
    for t in range(steps):
        assert np.array_equal(ov, os_), t
        assert iv.keys() == is_.keys()
        for key in iv:
            assert np.array_equal(iv[key], is_[key]) and iv[key].dtype == is_[key].dtype, (t, key)
        # mostly follow the line, sometimes act at random, so that episodes end both ways
        if obs == "state":
            act = np.where(rng.random(n) < 0.7, rng.integers(0, 7, n), np.where(ov < 7, ov, 3))
        else:
            act = rng.integers(0, 7, n)
        ov, rv, tv, trv, iv = vec.step(act)
        os_, rs, ts, trs, is_ = sync.step(act)
        assert np.array_equal(rv, rs) and rv.dtype == rs.dtype
        assert np.array_equal(tv, ts) and np.array_equal(trv, trs)
        results.append((tv.sum(), trv.sum()))
    vec.close()
    sync.close()
    return np.array(results).sum(axis=0)


@pytest.mark.parametrize("obs", ["state", "rows"])
def test_vector_env_equals_sync_vector_env_of_single_envs(obs):
    ends = _run_both(obs, 3, 400, seed=7, policy_seed=0, max_steps=60, random_start=True,
                     start_lateral=0.03, start_yaw=0.05, k=3)
    assert ends[0] > 0 and ends[1] > 0            # both terminations and truncations happened


@pytest.mark.parametrize("obs", ["state", "rows"])
def test_vector_env_with_default_starts_equals_sync_vector_env(obs):
    """Without random starts the autoreset takes the simulator's default start (no draws)."""
    ends = _run_both(obs, 3, 400, seed=5, policy_seed=1, max_steps=60, k=3)
    assert ends[0] > 0 and ends[1] > 0


def test_vector_env_partial_reset_and_list_seeds():
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       random_start=True)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(ENV_ID, random_start=True)] * 2)
    for env in (vec, sync):
        env.reset(seed=[5, 9])
    for _ in range(5):
        a = vec.step([0, 6])
        b = sync.step([0, 6])
    mask = np.array([False, True])
    ov, iv = vec.reset(options={"reset_mask": mask})
    os_, is_ = sync.reset(options={"reset_mask": mask})
    assert np.array_equal(ov, os_)
    for key in iv:
        assert np.array_equal(iv[key], is_[key]), key
    assert np.array_equal(a[0], b[0])


def test_rgb_array_render_is_headless_and_changes_as_the_robot_moves():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert 200 < first.shape[0] <= 700 and 200 < first.shape[1] <= 700
    obs = 3
    for _ in range(30):
        obs, *_ = env.step(follow(obs))
    later = env.render()
    assert later.shape == first.shape
    changed = np.any(later != first, axis=2)
    assert changed.sum() > 30                           # the robot moved, its trail grew
    trail_red = (later[..., 0] > 200) & (later[..., 1] < 80) & (later[..., 2] < 80)
    assert trail_red.sum() > 20
    strip = later[:24]                                  # the camera row, widened
    assert (strip[..., 0] <= 50).any() and (strip[..., 0] == 74).any()
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == first.shape


@pytest.mark.skipif(not HAVE_PYGAME, reason="pygame (optional, for render_mode='human') is absent")
def test_human_render_opens_a_window_headless():
    import pygame

    picture = gym.make(ENV_ID, render_mode="rgb_array")
    picture.reset(seed=0)
    expected = picture.render().shape
    env = gym.make(ENV_ID, render_mode="human")
    env.reset(seed=0)
    env.step(3)
    window = pygame.display.get_surface()
    assert window is not None and window.get_size() == (expected[1], expected[0])
    env.close()


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError):
        LineFollowEnv(obs="pixels")
    with pytest.raises(ValueError):
        LineFollowEnv(render_mode="ascii")
    env = LineFollowEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(7)
