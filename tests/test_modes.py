"""modes.py: each observation, action and reward mode, through the env and the vector env."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import linefollow  # noqa: F401  (registers the env)
from linefollow.config import ActionConfig, ConfigError, PhysicsConfig, RewardConfig, SimConfig
from linefollow.env.gym_env import LineFollowEnv, LineFollowVectorEnv
from linefollow.world import modes

MAX = PhysicsConfig().max_wheel_speed


@pytest.mark.parametrize("actions", modes.ACTION_MODES)
@pytest.mark.parametrize("obs", modes.OBS_MODES)
def test_every_mode_passes_the_gymnasium_checker(obs, actions):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # The brief's Box is in rad/s, [0, max-wheel-speed], not gymnasium's advised [-1, 1].
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space")
        check_env(LineFollowEnv(obs=obs, k=2, actions=actions), skip_render_check=True)


def test_action_spaces():
    assert LineFollowEnv().action_space == gym.spaces.Discrete(7)
    assert LineFollowEnv(actions="steer-speed").action_space == gym.spaces.Discrete(21)
    box = LineFollowEnv(actions="wheels").action_space
    assert isinstance(box, gym.spaces.Box) and box.shape == (2,)
    assert box.low.tolist() == [0, 0] and box.high.tolist() == [MAX, MAX]


def test_speed_modes_see_their_wheel_speeds_and_fixed_speed_does_not():
    assert LineFollowEnv(obs="rows", k=3).observation_space.shape == (3 * 50 * 3,)
    env = LineFollowEnv(obs="rows", k=3, actions="wheels")
    space = env.observation_space
    assert isinstance(space, gym.spaces.Dict) and set(space.spaces) == {"camera", "wheels"}
    assert space["camera"].shape == (3 * 50 * 3,) and space["wheels"].shape == (2,)
    obs, _ = env.reset(seed=0)
    assert obs["wheels"].tolist() == [0.0, 0.0]           # standing still after a reset
    obs, *_ = env.step(np.array([20.0, 10.0], np.float32))
    assert obs["wheels"].tolist() == [20.0, 10.0]


def test_wheels_are_clamped_to_the_max_wheel_speed():
    env = LineFollowEnv(actions="wheels")
    env.reset(seed=0)
    w = env._fleet.act.wheels(np.array([[500.0, -5.0]]))
    assert w.tolist() == [[MAX, 0.0]]
    slow = SimConfig(physics=PhysicsConfig(max_wheel_speed=10.0))
    ss = LineFollowVectorEnv(2, actions="steer-speed", sim_cfg=slow)
    ss.reset(seed=0)
    for _ in range(5):                                     # faster, forward: at most the cap
        ss.step(np.array([3 * 3 + 2, 3 * 3 + 2]))
    assert ss._fleet.act.speed.tolist() == [10.0, 10.0]


def test_steer_speed_changes_the_speed_by_its_step():
    cfg = SimConfig(actions=ActionConfig(speed=15.0, speed_step=5.0))
    env = LineFollowEnv(obs="state", actions="steer-speed", sim_cfg=cfg)
    env.reset(seed=0)
    obs, *_ = env.step(3 * 3 + 2)                          # forward, faster
    assert obs["wheels"].tolist() == [20.0, 20.0]
    obs, *_ = env.step(0 * 3 + 0)                          # sharp left, slower
    assert obs["wheels"] == pytest.approx([15 + 15 / 7, 15 - 15 / 7])
    env.reset(seed=0)
    obs, *_ = env.step(3 * 3 + 1)                          # a reset restores the base speed
    assert obs["wheels"].tolist() == [15.0, 15.0]


def test_steer_matches_the_original_actions_bit_for_bit():
    """actions='steer' is the default: same observations and rewards as the plain simulator."""
    from linefollow.engines.core.simulator import Simulator

    env = LineFollowEnv(obs="state")
    obs, _ = env.reset(seed=0)
    sim = Simulator(env.track, 1)
    sim.reset()
    for a in [3, 2, 3, 4, 3, 3, 1, 3] * 10:
        obs, r, term, trunc, _ = env.step(a)
        f = sim.step(np.array([a]))
        assert (obs, r, term) == (int(f.state[0]), float(f.reward[0]), bool(f.lost[0]))


def test_progress_reward_is_metres_along_the_line_with_a_penalty_for_losing_it():
    cfg = SimConfig(reward=RewardConfig(reward="progress", progress_per_metre=2.0, lost_penalty=7.0))
    env = LineFollowEnv(obs="state", sim_cfg=cfg)
    env.reset(seed=0)
    before = env.sim.progress[0]
    _, r, *_ = env.step(3)
    assert r == pytest.approx(2.0 * (env.sim.progress[0] - before)) and r > 0
    env.reset(seed=0)
    total, lost = 0.0, False
    for _ in range(400):                                   # sharp left until the line is lost
        _, r, lost, _, info = env.step(0)
        total += r
        if lost:
            break
    assert lost and total == pytest.approx(2.0 * info["progress"] - 7.0)
    assert LineFollowEnv(reward="progress").sim.cfg.reward.reward == "progress"


def test_vector_env_equals_single_envs_in_the_speed_modes():
    n = 3
    kw = dict(obs="rows", k=2, actions="steer-speed", random_start=True, start_lateral=0.02)
    venv = LineFollowVectorEnv(n, **kw)
    envs = [LineFollowEnv(**kw) for _ in range(n)]
    vo, _ = venv.reset(seed=5)
    so = [e.reset(seed=5 + i)[0] for i, e in enumerate(envs)]
    assert all(np.array_equal(vo["camera"][i], so[i]["camera"]) for i in range(n))
    rng = np.random.default_rng(0)
    alive = np.ones(n, bool)
    for _ in range(30):
        acts = rng.integers(0, 21, size=n)
        vo, vr, vt, _, _ = venv.step(acts)
        for i in np.flatnonzero(alive):
            o, r, t, _, _ = envs[i].step(int(acts[i]))
            assert np.array_equal(vo["camera"][i], o["camera"])
            assert np.array_equal(vo["wheels"][i], o["wheels"]) and vr[i] == r and vt[i] == t
            alive[i] = not t
    assert not alive.all()                              # episodes ended on the way


def test_bad_modes_are_one_clear_error():
    with pytest.raises(ConfigError, match="actions = 'fly'.*steer, steer-speed, wheels"):
        ActionConfig(actions="fly")
    with pytest.raises(ConfigError, match="reward = 'gold'.*table, progress"):
        RewardConfig(reward="gold")
    with pytest.raises(ValueError, match="obs must be one of"):
        LineFollowEnv(obs="pose")
    env = LineFollowEnv(actions="steer-speed")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be in"):
        env.step(21)
