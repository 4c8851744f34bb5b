"""Gymnasium environments: one robot (``LineFollowEnv``) or N robots (``LineFollowVectorEnv``).

Both are thin layers over one batched ``engines.core.simulator.Simulator`` (a single env is its N = 1 case) and
share every rule through ``_Fleet``: start poses, observations, info. Registered on
``import linefollow`` as ``linefollow/LineFollow-v0``::

    env = gymnasium.make("linefollow/LineFollow-v0", track="race_city", obs="rows", k=4)
    envs = gymnasium.make_vec("linefollow/LineFollow-v0", num_envs=8,
                              vectorization_mode="vector_entry_point", obs="state")

The native vector env gives exactly what ``SyncVectorEnv`` of N single envs gives with the same
seeds (``reset(seed=s)`` seeds sub-env i with s + i), with autoreset mode NEXT_STEP.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from linefollow import config
from linefollow.config import (
    OBS_MODES,  # noqa: F401 - the public name of the observation modes
    STEP_LIMIT,
    MujocoConfig,
    SimConfig,
)
from linefollow.engines import simulator
from linefollow.engines.frame import Frame
from linefollow.env import checks
from linefollow.world import modes
from linefollow.world.track import Pose, Track, load_track

_INTS = (int, np.int64, np.int32)   # actions the single env's fast path takes (not bool)
RESET_OPTIONS = ("pose",)                        # the single env's reset(options=...) keys
VECTOR_RESET_OPTIONS = ("pose", "reset_mask")    # the vector env's
RENDER_FPS = 14  # the camera rate of the original (one env step per camera frame)


class _DefaultSteps(int):
    """The default step limit: an int that ``gym.make(..., max_episode_steps=M)`` overrides."""


MAX_STEPS = _DefaultSteps(STEP_LIMIT)   # about three laps at 15 rad/s
# gymnasium.utils.play: a/d left/right, q/e sharp, w forward, w+a / w+d slightly (noop=3)
KEYS_TO_ACTION = {("q",): 0, ("a",): 1, ("a", "w"): 2, ("w",): 3, ("d", "w"): 4, ("d",): 5,
                  ("e",): 6}


def _step_limit(max_steps: int | None, max_episode_steps: int | None) -> int | None:
    """The env's own limit follows Gymnasium's ``max_episode_steps`` unless given explicitly
    (then the smaller one ends the episode, as both would)."""
    max_steps = checks.whole("max_steps", max_steps, 1, none_ok=True)
    max_episode_steps = checks.whole("max_episode_steps", max_episode_steps, 1, none_ok=True)
    if max_episode_steps is None:
        return max_steps
    if max_steps is None or isinstance(max_steps, _DefaultSteps):
        return int(max_episode_steps)
    return min(int(max_steps), int(max_episode_steps))


def _as_track(track: str | Track, scale: float | None) -> Track:
    track = checks.track(track)
    if scale is not None:
        scale = checks.finite("scale", scale, positive=True)
    return track if isinstance(track, Track) else load_track(track, scale)


def _with_modes(sim_cfg: SimConfig | None, actions: str | None, reward: str | None) -> SimConfig:
    """``sim_cfg`` with the action and reward modes given to the env (None: keep its own)."""
    cfg = checks.instance("sim_cfg", sim_cfg, SimConfig) or SimConfig()
    if actions is not None:
        cfg = config.replace(cfg, actions=config.replace(cfg.actions, actions=actions))
    if reward is not None:
        cfg = config.replace(cfg, reward=config.replace(cfg.reward, reward=reward))
    return cfg


class _Fleet:
    """N robots of one Simulator seen as N episodes: start poses, observations, actions,
    rewards, info, trails (the modes are modes.py's)."""

    def __init__(self, n: int, track: str | Track, obs: str, k: int, max_steps: int | None,
                 random_start: bool, start_lateral: float, start_yaw: float,
                 sim_cfg: SimConfig | None, scale: float | None, backend: str | None,
                 trails: bool, engine: str = "core", mujoco: MujocoConfig | None = None):
        max_steps = checks.whole("max_steps", max_steps, 1, none_ok=True)
        k = checks.whole("k", k, 1)
        self.random_start = checks.flag("random_start", random_start)
        self.start_lateral = checks.finite("start_lateral", start_lateral)
        self.start_yaw = checks.finite("start_yaw", start_yaw)
        checks.instance("mujoco", mujoco, MujocoConfig)
        self.track = _as_track(track, scale)
        self.engine = engine
        self.sim = simulator(self.track, n, sim_cfg, max_steps=max_steps, engine=engine,
                             backend=backend, mujoco=mujoco)
        self.n = n
        self.length = self.track.length
        h, w = self.sim.camera.shape
        self.width = w
        self.row_index = h // 2
        cfg = self.sim.cfg
        self.act = modes.action_mode(cfg, n)
        self.obs = modes.observation(obs, n, w, k, cfg.physics.max_wheel_speed
                                     if self.act.learns_speed else None)
        self.rew = modes.reward_mode(cfg.reward, n)
        self.obs_mode = obs
        self.k = self.obs.k
        self.space: spaces.Space = self.obs.space
        self.trails: list[list[tuple[float, float]]] | None = [[] for _ in range(n)] if trails else None
        self._renderer = None

    # -- poses -------------------------------------------------------------------------------

    def start_pose(self, rng: np.random.Generator, pose: Pose | None) -> Pose:
        """``pose`` (a reset's option, checked) or a start drawn from ``rng``."""
        if pose is not None:
            return pose
        poses = self.track.start_poses
        p = poses[int(rng.integers(len(poses)))] if self.random_start else poses[0]
        if self.start_lateral > 0 or self.start_yaw > 0:
            d = rng.uniform(-self.start_lateral, self.start_lateral)
            dyaw = rng.uniform(-self.start_yaw, self.start_yaw)
            p = Pose(p.x - math.sin(p.yaw) * d, p.y + math.cos(p.yaw) * d, p.yaw + dyaw, p.name)
        return p

    @property
    def fixed_start(self) -> bool:
        """Whether every episode starts at the track's default start (no random draw)."""
        return not self.random_start and self.start_lateral <= 0 and self.start_yaw <= 0

    @property
    def fused_autoreset(self) -> bool:
        """Whether ``step_autoreset`` can do a vector env step: the compiled backend without
        sensor noise, the steering table, no trails to draw and no encoder reading in the
        observation."""
        sim = self.sim
        return (sim.backend == "numba" and sim.physics.sensor_noise <= 0
                and type(self.act) is modes.SteerActions and self.trails is None
                and self.obs.wheel_max is None)

    def step_autoreset(self, actions: np.ndarray, again: np.ndarray, poses: list[Pose] | None):
        """``step(actions, again)`` followed by ``reset`` of robots ``again`` at ``poses`` (one
        per such robot, None for the default start), in one compiled call
        (``Simulator.step_autoreset``, which checks the actions' range; only when
        ``fused_autoreset``): (frame, rewards), a reset robot's reward 0."""
        # The space's actions only: the table's last row (the stop command) is no action of
        # the space, and the kernel refuses an action that is not a row of the table it gets.
        table = self.act._clamped[:self.act.size]
        frame = self.sim.step_autoreset(actions, again, table, poses, encoders=False)
        self.obs.step(frame, None)      # no wheel speeds: the observation reads none
        reward = self.rew.rewards(frame, self.sim)
        if again.any():
            # The modes' resets take the mask as they take indices (np.flatnonzero: 10 us).
            self.act.reset(again)
            self.rew.reset(again, self.sim)
            self.obs.reset(again, frame)
            if reward is not frame.reward:   # the kernel's own rewards are 0 there already
                reward[again] = 0.0
        return frame, reward

    def reset(self, idx, poses: list[Pose] | None) -> Frame:
        """Reset robots ``idx`` to ``poses`` (None: the default start, as ``start_pose`` gives
        when ``fixed_start``; the simulator caches its projection)."""
        frame = self.sim.reset(np.asarray(idx, dtype=np.int64), poses)
        self.act.reset(idx)
        self.rew.reset(idx, self.sim)
        self.obs.reset(idx, frame)
        if self.trails is not None:
            for i in idx:
                self.trails[i] = [(float(self.sim.x[i]), float(self.sim.y[i]))]
        return frame

    def step(self, actions: np.ndarray, stop: np.ndarray | None = None):
        """Checked actions for one frame (robots in ``stop`` stand still): (frame, rewards)."""
        wheels = self.act.wheels(actions, stop)
        frame = self.sim.step_wheels(wheels)
        self.obs.step(frame, wheels)
        reward = self.rew.rewards(frame, self.sim)
        if self.trails is not None:
            for i in range(self.n):
                self.trails[i].append((float(self.sim.x[i]), float(self.sim.y[i])))
        return frame, reward

    # -- observations and info ---------------------------------------------------------------

    def observations(self) -> np.ndarray:
        """Batched observations (N, ...) of every robot, fresh arrays."""
        return self.obs.batch()

    def info(self, i: int) -> dict[str, Any]:
        return step_info(float(self.sim.progress[i]), float(self.sim.cross_track[i]), self.length)

    def infos(self, frame: Frame, mask: np.ndarray | None) -> dict[str, Any]:
        """Vector info of ``frame`` in the SyncVectorEnv layout: arrays plus ``_key`` masks
        (None: every robot, the frame's own arrays without the masking)."""
        if frame.progress is None:     # not from a compiled step: the simulator's, now
            prog, cross, laps = self.sim.where()
        else:
            prog, cross, laps = frame.progress, frame.cross_track, frame.laps
        if mask is None:
            mask = np.ones(self.n, dtype=bool)
        else:
            prog, cross, laps = (np.where(mask, a, 0) for a in (prog, cross, laps))
        return {"progress": prog, "_progress": mask, "laps": laps, "_laps": mask.copy(),
                "cross_track": cross, "_cross_track": mask.copy()}

    # -- rendering ---------------------------------------------------------------------------

    def draw(self, i: int, frame: Frame) -> np.ndarray:
        """Top-down RGB picture of robot i: track, robot, trail, and the camera row it sees."""
        if self._renderer is None:
            from linefollow.world.render import TopDownRenderer

            self._renderer = TopDownRenderer(self.track, self.sim.camera)
        sim = self.sim
        return self._renderer.draw(float(sim.x[i]), float(sim.y[i]), float(sim.yaw[i]),
                                   np.asarray(self.trails[i]), frame.image[i, self.row_index])


_ARGS_DOC = """
    Args:
        track: ``"race_city"`` (default), ``"race_city_inner"``, ``"random:SEED"``, a PNG drawing
            (with ``scale``) or a ``track.Track``.
        obs: ``"state"``, ``"row"`` or ``"rows"`` (see Observation Space).
        k: rows stacked for ``obs="rows"`` (default 4).
        max_steps: steps after which an episode is truncated (default 3500, about 3 laps at
            15 rad/s); ``None`` for no limit.
        random_start: start at a random one of the track's start poses (default: its first).
        start_lateral: start up to this many metres left or right of the start pose (uniform,
            default 0).
        start_yaw: start turned by up to this many radians (uniform, default 0).
        sim_cfg: a ``config.SimConfig`` (robot, camera, wheel speeds; default the original's).
        scale: metres per pixel of a PNG drawing given as ``track``.
        backend: ``"numba"`` or ``"numpy"`` simulator (default numba when installed).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (pygame window).
        actions: ``"steer"``, ``"steer-speed"``, ``"wheels"`` or ``"wheels-normalised"`` (default: ``sim_cfg``'s, steer).
        reward: ``"table"`` or ``"progress"`` (default: ``sim_cfg``'s, table).
        engine: ``"core"`` (the batched simulator) or ``"mujoco"`` (the MuJoCo rigid-body
            engine, extra ``mujoco``): the same spaces, modes and ``info`` keys in both.
        mujoco: the MuJoCo engine's ``MujocoConfig`` (default: the calibrated one).
"""


class LineFollowEnv(gym.Env):
    __doc__ = """The 3pi robot follows the black line of a race track with a one-row camera.

    The robot drives at the original's base wheel speed (15 rad/s = 0.6 m/s by default); every
    step is one camera frame (1/14 s) for which one of seven steering commands is held.

    ## Action Space

    ``Discrete(7)``, the original's steering actions (``linear.x`` = right wheel, ``linear.y`` =
    left wheel, speed = base wheel speed in rad/s):

    | Num | Action         | wheel speeds (right, left)           |
    |-----|----------------|--------------------------------------|
    | 0   | sharp left     | (speed + speed/7, speed - speed/7)   |
    | 1   | left           | (speed + speed/8.5, speed - speed/8.5) |
    | 2   | slightly left  | (speed + speed/10, speed - speed/10) |
    | 3   | forward        | (speed, speed)                       |
    | 4   | slightly right | (speed - speed/10, speed + speed/10) |
    | 5   | right          | (speed - speed/8.5, speed + speed/8.5) |
    | 6   | sharp right    | (speed - speed/7, speed + speed/7)   |

    That is ``actions="steer"``, the default. ``actions="steer-speed"``: ``Discrete(21)``, action
    = 3 x steering + speed change (slower, keep, faster by ``speed_step``; each episode starts at
    the base speed). ``actions="wheels"``: ``Box(0, max_wheel_speed, (2,))``, the (right, left)
    wheel speeds; ``actions="wheels-normalised"``: the same as ``Box(-1, 1, (2,))`` (-1 stopped,
    1 ``max_wheel_speed``), the normalised Box SB3's SAC and PPO want (``check_env`` passes it
    without a warning). Commands are clamped to [0, ``max_wheel_speed``]. When speed is learned
    (steer-speed, wheels, wheels-normalised) the observation is a Dict: ``camera`` (below) and ``wheels``, the two
    wheel speeds the encoders read after the last step (the command for a kinematic robot; 0
    after a reset). All modes: modes.py.

    ## Observation Space

    | ``obs``  | space                                  | what                                  |
    |----------|----------------------------------------|---------------------------------------|
    | "state"  | ``Discrete(8)``                        | the line state (perception.py): 0 far left ... 3 middle ... 6 far right, 7 lost |
    | "row"    | ``Box(0, 255, (W*3,), uint8)``         | the raw camera row: W = 50 pixels x R, G, B, as the bytes of ``/camera/image_raw`` (``obs.reshape(W, 3)``); column 0 is the robot's left |
    | "rows"   | ``Box(0, 255, (k*W*3,), uint8)``       | the last k raw rows, oldest first (``obs.reshape(k, W, 3)``); after a reset all k are the first frame |

    Grey levels: line 0, road 74, nothing (beyond the road) 178. The spaces are flat (1-D) so
    that Stable-Baselines3's checker accepts them without warnings.

    ## Rewards

    ``reward="table"`` (default): the reward of the new line state: 0 in the middle (3), -1
    slightly off (2, 4), -2 off (1, 5), -3 far off (0, 6) and -1000 when the line is lost (7).
    ``reward="progress"``: ``progress_per_metre`` x metres along the line in the step, minus
    ``lost_penalty`` when the line is lost (``config.RewardConfig``).

    ## Starting State

    The track's first start pose (for ``race_city`` the original's reset pose on the bottom
    straight, 2.1 m before the first hairpin), or with ``random_start`` a random one of its start
    poses, optionally shifted sideways by up to ``start_lateral`` m and turned by up to
    ``start_yaw`` rad (uniform). ``reset(options={"pose": (x, y, yaw)})`` starts at a given pose.

    ## Episode End

    * Termination: the line is lost (no line pixel in the camera row).
    * Truncation: ``max_steps`` steps (default 3500, about three laps at 15 rad/s).

    A step after the end (without ``reset``) warns once, as CartPole's does, and steps on.

    ``info`` (every step and reset): ``progress`` (metres along the line since the reset),
    ``laps`` (whole laps driven), ``cross_track`` (signed distance to the line, m, left positive).
    """ + _ARGS_DOC

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": RENDER_FPS}

    def __init__(self, track: str | Track = "race_city", obs: str = "state", k: int = 4,
                 max_steps: int | None = MAX_STEPS, random_start: bool = False,
                 start_lateral: float = 0.0, start_yaw: float = 0.0,
                 sim_cfg: SimConfig | None = None, scale: float | None = None,
                 backend: str | None = None, render_mode: str | None = None,
                 actions: str | None = None, reward: str | None = None, engine: str = "core",
                 mujoco: MujocoConfig | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self._fleet = _Fleet(1, track, obs, k, max_steps, random_start, start_lateral, start_yaw,
                             _with_modes(sim_cfg, actions, reward), scale, backend,
                             trails=render_mode is not None, engine=engine, mujoco=mujoco)
        self.sim = self._fleet.sim
        self.track = self._fleet.track
        self.observation_space = self._fleet.space
        self.action_space = self._fleet.act.space
        self._frame: Frame | None = None
        self._ended = self._warned = False   # the episode ended; the warning of that given
        self._window = None
        self._clock = None
        self._fast = self._fast_step()
        self._size = self._fleet.act.size if self._fleet.act.discrete else 0

    def _fast_step(self):
        """The default modes without rendering: ``Simulator.single_stepper`` (one compiled call
        per step, no arrays built), else None. The general path gives the same numbers."""
        f = self._fleet
        if (self.render_mode is not None or f.engine != "core"
                or type(f.obs) is not modes.StateObservation
                or type(f.act) is not modes.SteerActions or type(f.rew) is not modes.TableReward):
            return None
        return self.sim.single_stepper(f.act._clamped)

    def get_keys_to_action(self) -> dict[tuple[str, ...], int]:
        """Keys for ``gymnasium.utils.play.play(env, noop=3)`` (``KEYS_TO_ACTION``)."""
        return dict(KEYS_TO_ACTION)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        pose = checks.pose(checks.reset_options(options, RESET_OPTIONS).get("pose"))
        super().reset(seed=seed)
        pose = self._fleet.start_pose(self.np_random, pose)
        self._frame = self._fleet.reset([0], [pose])
        self._ended = self._warned = False
        if self.render_mode == "human":
            self.render()
        return self._fleet.obs.single(0), self._fleet.info(0)

    def step(self, action):
        if self._frame is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._ended:
            self._warn_ended()
        if (self._fast is not None and type(action) in _INTS and 0 <= action < self._size):
            st, r, lost, trunc, p, c = self._fast(action)
            self._ended = lost or trunc
            return st, r, lost, trunc, step_info(p, c, self._fleet.length)
        a = checks.action_array(action, self.action_space.shape, f"action must be in {self.action_space}")
        try:
            a = self._fleet.act.check(a)
        except ValueError:
            raise ValueError(f"action must be in {self.action_space}, not {action!r}") from None
        frame, reward = self._fleet.step(a)
        self._frame = frame
        self._ended = bool(frame.lost[0] or frame.truncated[0])
        info = self._fleet.info(0)
        if self.render_mode == "human":
            self.render()
        return (self._fleet.obs.single(0), float(reward[0]), bool(frame.lost[0]),
                bool(frame.truncated[0]), info)

    def _warn_ended(self) -> None:
        """Stepping on after an episode's end is undefined in Gymnasium: say so once (as
        CartPole does), then step on (the robot keeps driving; a truncated one stays so)."""
        if not self._warned:
            gym.logger.warn("step() called after this episode ended (terminated or truncated); "
                            "call reset() first: what follows is outside the episode")
            self._warned = True

    def __getstate__(self):
        # the fast path is a closure over the simulator's arrays and the window is pygame's:
        # neither pickles; both are made again (a copy steps its own simulator)
        state = dict(self.__dict__)
        state.update(_fast=None, _window=None, _clock=None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._fast = self._fast_step()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; "
                            "make the env with render_mode='rgb_array' or 'human'")
            return None
        if self._frame is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        img = self._fleet.draw(0, self._frame)
        if self.render_mode == "rgb_array":
            return img
        from linefollow.world.render import show_human

        self._window, self._clock = show_human(img, self._window, self._clock,
                                               self.metadata["render_fps"])
        return None

    def close(self):
        if self._window is not None:
            from linefollow.world.render import close_human

            close_human()
            self._window = None
        super().close()


class LineFollowVectorEnv(VectorEnv):
    __doc__ = """N robots on one track in one batched simulator: ``LineFollowEnv`` x N.

    Spaces, rewards, start states and episode ends are those of ``LineFollowEnv`` for every
    sub-env; results equal ``SyncVectorEnv`` of N ``LineFollowEnv`` with the same seeds
    (``reset(seed=s)`` seeds sub-env i with s + i). Autoreset mode NEXT_STEP (default): the step
    after a sub-env ended resets it (its action is ignored; reward 0, not terminated or
    truncated); DISABLED: that step raises ``ResetNeeded`` instead.
    ``reset(options={"reset_mask": mask})`` resets only the masked sub-envs. ``info`` holds
    arrays ``progress``, ``laps``, ``cross_track`` with their ``_key`` masks. With the steering
    actions, no rendering and the numba backend, a step and its autoreset are one compiled call
    (the same results as the general path).

    Args:
        num_envs: number of robots (sub-envs).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``DISABLED`` (its value in
            ``metadata["autoreset_mode"]``).
    """ + _ARGS_DOC.split("Args:\n", 1)[1]

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, track: str | Track = "race_city", obs: str = "state",
                 k: int = 4, max_steps: int | None = MAX_STEPS, random_start: bool = False,
                 start_lateral: float = 0.0, start_yaw: float = 0.0,
                 sim_cfg: SimConfig | None = None, scale: float | None = None,
                 backend: str | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None, actions: str | None = None,
                 reward: str | None = None, engine: str = "core",
                 mujoco: MujocoConfig | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP):
        num_envs = checks.whole("num_envs", num_envs, 1)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.metadata = {**self.metadata, "autoreset_mode": _autoreset_mode(autoreset_mode)}
        self.autoreset_mode = self.metadata["autoreset_mode"]
        self._no_autoreset = self.autoreset_mode is AutoresetMode.DISABLED
        max_steps = _step_limit(max_steps, max_episode_steps)   # make_vec passes the spec's
        self.num_envs = num_envs
        self.render_mode = render_mode
        self._fleet = _Fleet(num_envs, track, obs, k, max_steps, random_start, start_lateral,
                             start_yaw, _with_modes(sim_cfg, actions, reward), scale, backend,
                             trails=render_mode is not None, engine=engine, mujoco=mujoco)
        self.sim = self._fleet.sim
        self.track = self._fleet.track
        self.single_observation_space = self._fleet.space
        self.single_action_space = self._fleet.act.space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._frame: Frame | None = None
        self._fused = self._fleet.fused_autoreset   # step and autoreset in one compiled call
        act = self._fleet.act
        self._actions_are = ("actions must be " + (f"{num_envs} whole number(s) 0-{act.size - 1}"
                             if act.discrete else f"{num_envs} pair(s) of wheel speeds"))

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random()
        return self._rngs[i]

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        n = self.num_envs
        seeds = _seeds(seed, n)
        options = checks.reset_options(options, VECTOR_RESET_OPTIONS)
        pose = checks.pose(options.get("pose"))
        mask = options.get("reset_mask")
        if mask is None:
            mask = np.ones(n, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) "
                                 "with at least one True")
        if isinstance(seed, (int, np.integer)):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        idx = [int(i) for i in np.flatnonzero(mask)]
        for i in idx:
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        poses = [self._fleet.start_pose(self._rng(i), pose) for i in idx]
        self._frame = self._fleet.reset(idx, poses)
        self._autoreset[mask] = False
        return self._fleet.observations(), self._fleet.infos(self._frame, mask)

    def step(self, actions):
        if self._frame is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        # The fused step checks the actions' range itself, before anything changes; new start
        # poses are drawn before it, so with them the range is checked here first.
        fleet = self._fleet
        fused = self._fused
        actions = checks.action_array(actions, self.action_space.shape, self._actions_are)
        actions = fleet.act.check(actions, ranged=not (fused and fleet.fixed_start))
        again = self._autoreset      # these robots stand still and are reset below
        if self._no_autoreset and again.any():
            raise gym.error.ResetNeeded(
                f"sub-env(s) {np.flatnonzero(again).tolist()} ended: with autoreset_mode "
                "DISABLED reset them (reset(options={'reset_mask': mask})) before step()")
        if fused:                    # the same numbers in one compiled call
            poses = None if fleet.fixed_start else self._starts(np.flatnonzero(again))
            frame, reward = fleet.step_autoreset(actions, again, poses)
            self._frame = frame
            self._autoreset = frame.lost | frame.truncated
            return (self._fleet.observations(), reward, frame.lost, frame.truncated,
                    self._fleet.infos(frame, None))
        frame, reward = self._fleet.step(actions, again)
        reward = reward.copy()
        terminated = frame.lost.copy()
        truncated = frame.truncated.copy()
        if again.any():
            frame = self.restart(again)
            reward[again] = 0.0
            terminated[again] = False
            truncated[again] = False
        self._frame = frame
        self._autoreset = terminated | truncated
        return (self._fleet.observations(), reward, terminated, truncated,
                self._fleet.infos(frame, None))

    def _starts(self, idx: np.ndarray) -> list[Pose] | None:
        """The new start poses of sub-envs ``idx`` at an autoreset, each from its own generator
        in this order; None for the default start (no draw)."""
        if self._fleet.fixed_start or not len(idx):
            return None
        return [self._fleet.start_pose(self._rng(int(i)), None) for i in idx]

    def restart(self, mask: np.ndarray) -> Frame:
        """Reset the masked sub-envs to new start poses now, as an autoreset does (each from
        its own generator; the default start needs no draw and no new projection). For
        same-step autoreset (``sb3.LineFollowVecEnv``); returns the frame of all robots."""
        idx = np.flatnonzero(mask)
        frame = self._fleet.reset(idx, self._starts(idx))
        self._frame = frame
        self._autoreset = self._autoreset & ~mask      # a new array: step() holds the old one
        return frame

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        if self._frame is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        return tuple(self._fleet.draw(i, self._frame) for i in range(self.num_envs))


def _autoreset_mode(mode: str | AutoresetMode) -> AutoresetMode:
    """NEXT_STEP (Gymnasium's default) or DISABLED; SAME_STEP is ``sb3.make_vec``'s."""
    try:
        mode = AutoresetMode(mode)
    except ValueError:
        mode = None
    if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED):
        raise ValueError("autoreset_mode must be AutoresetMode.NEXT_STEP or DISABLED "
                         "(SB3's same-step autoreset: linefollow.learners.sb3.make_vec)")
    return mode


def _seeds(seed: Any, n: int) -> list[int | None]:
    """The vector env's ``reset(seed=...)``: None, an int (sub-env i gets seed + i) or n seeds."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        return [int(seed) + i for i in range(n)]
    if isinstance(seed, (str, bytes)) or not hasattr(seed, "__len__"):
        raise TypeError(f"seed must be None, an int or a list of {n} ints, not {seed!r}")
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"{len(seeds)} seeds for {n} sub-envs")
    return [None if s is None else checks.whole("a sub-env's seed", s, 0) for s in seeds]


def step_info(progress: float, cross_track: float, length: float) -> dict[str, Any]:
    """The single env's info: metres along the line, whole laps, cross-track error [m]."""
    return {"progress": progress, "laps": math.floor(progress / length), "cross_track": cross_track}
