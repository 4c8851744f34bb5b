"""What a Gymnasium user can hand the envs wrongly, and the errors they get: a TypeError for a
value of the wrong kind, a ValueError for a wrong value, ResetNeeded for a step that needs a
reset (env/checks.py), each raised before anything changes; and pickling and copying, which
SB3's SubprocVecEnv and Ray need."""

from __future__ import annotations

import copy
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import linefollow  # noqa: F401  (registers the env)
from linefollow.config import MujocoConfig, SimConfig
from linefollow.env.gym_env import LineFollowEnv, LineFollowVectorEnv

KINDS = ("single", "vector")


def _env(kind: str, n: int = 2, **kw):
    return LineFollowEnv(**kw) if kind == "single" else LineFollowVectorEnv(n, **kw)


def _action(kind: str, a, n: int = 2):
    return a if kind == "single" else np.array([a] * n)


def _where(env) -> np.ndarray:
    sim = env.unwrapped.sim
    return np.concatenate([sim.x, sim.y, sim.yaw, sim.steps])


@pytest.mark.parametrize("kind", KINDS)
def test_reset_options_must_be_a_dict_of_known_keys(kind):
    env = _env(kind)
    env.reset(seed=0)
    before = _where(env)
    for bad in ("x", [("pose", (0, 0, 0))], 3):
        with pytest.raises(TypeError, match="options must be a dict"):
            env.reset(options=bad)
    allowed = "'pose'" if kind == "single" else "'pose', 'reset_mask'"
    with pytest.raises(ValueError, match=f"unknown reset option.*'bogus'.*{allowed}"):
        env.reset(options={"bogus": 1})
    np.testing.assert_array_equal(_where(env), before)
    env.reset(options={})           # an empty dict and None are no options
    env.reset(options=None)


@pytest.mark.parametrize("kind", KINDS)
def test_a_start_pose_or_range_that_is_not_finite_is_refused_at_reset(kind):
    env = _env(kind)
    env.reset(seed=0)
    before = _where(env)
    p = env.unwrapped.track.start_poses[0]
    for bad in ((np.nan, p.y, 0.0), (p.x, np.inf, 0.0), (p.x, p.y, -np.inf)):
        with pytest.raises(ValueError, match="three finite numbers"):
            env.reset(options={"pose": bad})
    for bad in ((p.x, p.y), "abc", (p.x, p.y, "0")):
        with pytest.raises(TypeError, match=r"\(x, y, yaw\)"):
            env.reset(options={"pose": bad})
    np.testing.assert_array_equal(_where(env), before)
    env.reset(options={"pose": np.array([p.x, p.y, 0.1])})     # numpy numbers are numbers
    assert env.unwrapped.sim.yaw[0] == 0.1
    for name in ("start_lateral", "start_yaw"):
        for bad in (np.nan, np.inf, -0.1):
            with pytest.raises(ValueError, match=f"{name} must be a finite non-negative"):
                _env(kind, **{name: bad})


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("actions", ["steer", "steer-speed", "wheels", "wheels-normalised"])
def test_complex_misshapen_or_nan_actions_are_refused(kind, actions):
    env = _env(kind, actions=actions)
    env.reset(seed=0)
    space = env.action_space
    good = space.sample()
    before = _where(env)
    with pytest.raises(TypeError, match="real numbers"):
        env.step(good + 1j)
    with pytest.raises(TypeError, match="real numbers"):
        env.step("ab")
    for bad in (good[None], np.stack([good, good])):
        with pytest.raises(ValueError, match=re.escape(f"shape {space.shape}")):
            env.step(bad)
    with pytest.raises(ValueError) as nan:
        env.step(np.full(space.shape, np.nan))
    assert "\n" not in str(nan.value)      # one line, whatever the number of robots
    np.testing.assert_array_equal(_where(env), before)
    env.step(good)


@pytest.mark.parametrize("kind", KINDS)
def test_counts_must_be_integers(kind):
    for name, bad in (("k", 2.5), ("k", "4"), ("k", True), ("max_steps", 2.5),
                      ("max_steps", np.float64(100))):
        with pytest.raises(TypeError, match=f"{name} must be an integer"):
            _env(kind, obs="rows", **{name: bad})
    with pytest.raises(ValueError, match="k must be at least 1"):
        _env(kind, obs="rows", k=0)
    env = _env(kind, obs="rows", k=np.int64(3))     # numpy's integers are integers
    space = env.observation_space if kind == "single" else env.single_observation_space
    assert space.shape == (3 * 50 * 3,)
    if kind == "vector":
        with pytest.raises(TypeError, match="num_envs must be an integer"):
            LineFollowVectorEnv(2.5)
        with pytest.raises(TypeError, match="max_episode_steps must be an integer"):
            LineFollowVectorEnv(2, max_episode_steps=2.5)


@pytest.mark.parametrize("kind", KINDS)
def test_config_arguments_of_the_wrong_type_name_the_type_expected(kind):
    for kw, words in (({"sim_cfg": "x"}, "sim_cfg must be a linefollow.config.SimConfig"),
                      ({"sim_cfg": {}}, "sim_cfg must be a linefollow.config.SimConfig"),
                      ({"sim_cfg": MujocoConfig()}, "sim_cfg must be a linefollow.config.Sim"),
                      ({"mujoco": SimConfig()}, "mujoco must be a linefollow.config.MujocoConfig"),
                      ({"track": 3}, "track must be a track's name"),
                      ({"random_start": "no"}, "random_start must be True or False"),
                      ({"scale": "x"}, "scale must be a real number"),
                      ({"start_yaw": "0.1"}, "start_yaw must be a real number")):
        with pytest.raises(TypeError, match=words):
            _env(kind, **kw)
    with pytest.raises(ValueError, match="scale must be a finite positive"):
        _env(kind, scale=float("nan"))


def _stepped(kind: str, **kw):
    env = _env(kind, n=3, random_start=True, start_lateral=0.02, **kw)
    env.reset(seed=1)
    for t in range(25):     # past a robot's end, so that an autoreset is pending or done
        env.step(_action(kind, (t * 5) % 7, n=3))
    return env


def _same_steps(envs, kind: str, steps: int = 40) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")    # the single env's warning of a step after the end
        for t in range(steps):
            act = _action(kind, (t * 3) % 7, n=3)
            first, *others = (env.step(act)[:4] for env in envs)
            for other in others:
                for x, y in zip(first, other):
                    np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("obs", ["state", "rows"])
def test_a_pickled_or_copied_env_steps_on_as_the_original(kind, obs):
    """The single env's fast path is a closure over its simulator: a copy makes its own (a
    deepcopy that kept it stepped the original's robot), and the floor stays read-only, so
    the copy's kernels are the ones compiled already (numba types a writeable array apart)."""
    from linefollow.engines.core import _kernels

    kw = {"obs": obs, "max_steps": 30}
    env, twin = _stepped(kind, **kw), _stepped(kind, **kw)
    sim = env.unwrapped.sim
    kernels = [sim.kernel(name) for name in _kernels._KERNELS + _kernels._THREADED]
    compiled = [len(k.signatures) for k in kernels]
    clone, dup = pickle.loads(pickle.dumps(env)), copy.deepcopy(env)
    assert clone.unwrapped.sim is not sim and dup.unwrapped.sim is not sim
    _same_steps([env, twin, clone, dup], kind)
    assert [len(k.signatures) for k in kernels] == compiled


@pytest.mark.slow
def test_sb3_subprocvecenv_runs_pickled_envs_as_dummyvecenv_does():
    """SubprocVecEnv (forkserver) pickles each env's function, here one holding a made env,
    into its worker process."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    def fns():
        return [lambda e=e: e for e in (LineFollowEnv(obs="rows", k=2) for _ in range(2))]

    sub, dummy = SubprocVecEnv(fns(), start_method="forkserver"), DummyVecEnv(fns())
    try:
        sub.seed(3)
        dummy.seed(3)
        np.testing.assert_array_equal(sub.reset(), dummy.reset())
        for t in range(10):
            act = np.array([t % 7, (3 * t) % 7])
            for x, y in zip(sub.step(act)[:3], dummy.step(act)[:3]):
                np.testing.assert_array_equal(x, y)
    finally:
        sub.close()


def _until_a_robot_ends(env) -> np.ndarray:
    for _ in range(100):
        _, _, term, trunc, _ = env.step(np.array([3, 0]))
        if (term | trunc).any():
            return term | trunc
    raise AssertionError("no episode ended")


def test_vector_autoreset_mode_next_step_or_disabled():
    """NEXT_STEP (the default, as Gymnasium's vector envs): the step after an end resets that
    sub-env. DISABLED: that step raises ResetNeeded until reset(options={"reset_mask": ...})."""
    env = LineFollowVectorEnv(2, max_steps=20)
    assert env.metadata["autoreset_mode"] is gym.vector.AutoresetMode.NEXT_STEP
    env.reset(seed=0)
    ended = _until_a_robot_ends(env)
    _, reward, term, trunc, info = env.step(np.array([3, 3]))
    assert not (term | trunc)[ended].any() and (reward[ended] == 0).all()
    assert (info["progress"][ended] == 0).all()

    off = gym.make_vec("linefollow/LineFollow-v0", num_envs=2,
                       vectorization_mode="vector_entry_point", max_episode_steps=20,
                       autoreset_mode=gym.vector.AutoresetMode.DISABLED)
    assert off.metadata["autoreset_mode"] is gym.vector.AutoresetMode.DISABLED
    assert LineFollowVectorEnv.metadata["autoreset_mode"] is gym.vector.AutoresetMode.NEXT_STEP
    off.reset(seed=0)
    ended = _until_a_robot_ends(off)
    before = _where(off)
    with pytest.raises(gym.error.ResetNeeded, match=r"sub-env\(s\) \[\d\] ended"):
        off.step(np.array([3, 3]))
    np.testing.assert_array_equal(_where(off), before)
    off.reset(options={"reset_mask": ended})
    off.step(np.array([3, 3]))
    with pytest.raises(ValueError, match="autoreset_mode must be"):
        LineFollowVectorEnv(2, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


@pytest.mark.parametrize("make", [LineFollowEnv, lambda: gym.make("linefollow/LineFollow-v0")])
def test_a_single_env_stepped_after_its_end_warns_once_as_cartpole(make):
    env = make()
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")       # no warning within an episode
        while not env.step(3)[2]:            # straight on into the hairpin: the line is lost
            pass
    with pytest.warns(UserWarning, match="call reset"):
        env.step(3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")       # once an episode
        env.step(3)
        env.reset()
        env.step(3)


@pytest.mark.slow
def test_the_mujoco_engine_checks_and_pickles_as_the_core():
    """Its model and data pickle (MuJoCo's own); its module, GL renderer and threads are made
    again. A NaN pose is refused at reset, not by MuJoCo's warning at the next step."""
    from tests.test_mujoco import WHY

    if WHY is not None:
        pytest.skip(WHY)
    for kind in KINDS:
        with pytest.raises(TypeError, match="mujoco must be a linefollow.config.MujocoConfig"):
            _env(kind, engine="mujoco", mujoco="x")
        env = _env(kind, n=3, engine="mujoco", obs="rows", k=2, max_steps=12)
        env.reset(seed=1)
        with pytest.raises(ValueError, match="three finite numbers"):
            env.reset(options={"pose": (np.inf, 0.0, 0.0)})
        with pytest.raises(TypeError, match="real numbers"):
            env.step(_action(kind, 3 + 1j, n=3))
        _same_steps([env], kind, steps=15)     # past an end: the single env's warning
        clone, dup = pickle.loads(pickle.dumps(env)), copy.deepcopy(env)
        _same_steps([env, clone, dup], kind, steps=10)
        for e in (env, clone, dup):
            e.close()
