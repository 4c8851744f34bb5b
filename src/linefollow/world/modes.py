"""What a learner sees, commands and is rewarded for: each mode defined once, here.

The Gymnasium env and the native vector env (env.py), the DQN (dqn.py), the CEM driver (cem.py),
the command line and the config all read these classes through the three factories
``observation``, ``action_mode`` and ``reward_mode``; a new mode is one class plus one entry in
its table.

* Observations (``obs``): ``state`` (the line state 0-7), ``row`` (the raw camera row),
  ``rows`` (the last k raw rows). When the action mode learns speed, the observation is a Dict of
  that camera part and ``wheels``: the two wheel speeds its encoders read (``Frame.wheel_speeds``;
  the command where nothing measures them) -- what the robot itself knows of its speed, never its
  map pose. Beside it each Observation keeps ``peak``, the largest change of the mean wheel speed
  its encoders saw between two frames since the episode began (a fraction of the cap): the grip
  the robot has found (see ``Observation.step``).
* Actions (``ActionConfig.actions``): ``steer`` (the original's 7 at the fixed base speed),
  ``steer-speed`` (7 steering x 3 speed changes), ``wheels`` (a Box of both wheel speeds),
  ``wheels-normalised`` (the same in [-1, 1], for SB3's SAC and PPO).
  Every command is clamped to ``[0, PhysicsConfig.max_wheel_speed]``.
* Rewards (``RewardConfig.reward``): ``table`` (the original's, per line state) or
  ``progress`` (metres along the line per step, a penalty for losing the line).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from linefollow.config import ACTION_MODES, OBS_MODES, REWARD_MODES, RewardConfig, SimConfig
from linefollow.world.actions import NUM_ACTIONS, STOP, wheel_table
from linefollow.world.perception import NUM_STATES, middle_rows

SPEED_CHANGES = (-1.0, 0.0, 1.0)      # steer-speed: slower, keep, faster (x speed_step)


# -- observations --------------------------------------------------------------------------------


class Observation:
    """Observations of N robots, kept up to date from the simulator's frames.

    ``reset(idx, frame)`` after robots ``idx`` were reset, ``step(frame, wheels)`` after every
    step with the wheel speeds commanded in it; ``batch()`` the (N, ...) env observations,
    ``single(i)`` robot i's; ``encode(batch)`` the (N, D) uint8 network input.
    """

    name = ""

    def __init__(self, n: int, width: int, k: int, wheel_max: float | None):
        self.n, self.width, self.k = n, width, k
        self.wheel_max = wheel_max
        self.wheels = np.zeros((n, 2), np.float32)
        self.peak = np.zeros(n)
        self.frame = None
        camera = self.camera_space()
        self.space = camera if wheel_max is None else spaces.Dict(
            {"camera": camera, "wheels": spaces.Box(0.0, wheel_max, (2,), np.float32)})
        self.input_size = self.camera_size() + (0 if wheel_max is None else 2)

    def reset(self, idx, frame) -> None:
        self.frame = frame
        if self.wheel_max is not None:   # else step() keeps neither (both stay 0)
            self.wheels[idx] = 0.0 if frame.wheel_speeds is None else frame.wheel_speeds[idx]
            self.peak[idx] = 0.0

    def step(self, frame, wheels: np.ndarray) -> None:
        """``wheels``: the speeds commanded in the step, used only when the frame has no
        encoder reading.

        ``peak`` tells the physics apart: without the friction circle the wheels reach a command
        at the torque limit (about 28 m/s^2 at the ground, tens of rad/s in one frame), with it
        no faster than mu g (about 1.5 rad/s a frame), so one start from rest shows which it is,
        and a driver can keep it in mind for the rest of the episode.
        """
        self.frame = frame
        if self.wheel_max is not None:
            new = wheels if frame.wheel_speeds is None else frame.wheel_speeds
            change = np.abs(new.mean(axis=1) - self.wheels.mean(axis=1)) / self.wheel_max
            np.maximum(self.peak, change, out=self.peak)
            self.wheels[:] = new

    def batch(self):
        cam = self.camera_batch()
        return cam if self.wheel_max is None else {"camera": cam, "wheels": self.wheels.copy()}

    def single(self, i: int):
        cam = self.camera_single(i)
        return cam if self.wheel_max is None else {"camera": cam, "wheels": self.wheels[i].copy()}

    def encode(self, batch) -> np.ndarray:
        if self.wheel_max is None:
            return self.camera_encode(batch)
        # wheel speeds as grey levels: 0 .. max_wheel_speed -> 0 .. 255, like the camera bytes
        w = np.rint(np.clip(batch["wheels"] / self.wheel_max, 0.0, 1.0) * 255.0).astype(np.uint8)
        return np.concatenate([self.camera_encode(batch["camera"]), w], axis=1)

    def row(self, frame) -> np.ndarray:
        """(N, W) grey camera rows: the middle row of each robot's image."""
        return middle_rows(frame.image)

    # per camera mode
    def camera_space(self) -> spaces.Space:
        raise NotImplementedError

    def camera_size(self) -> int:
        raise NotImplementedError

    def camera_batch(self) -> np.ndarray:
        raise NotImplementedError

    def camera_single(self, i: int):
        raise NotImplementedError

    def camera_encode(self, cam: np.ndarray) -> np.ndarray:
        """R of R8G8B8 (the camera is grey: R = G = B)."""
        return np.ascontiguousarray(cam[:, ::3])


class StateObservation(Observation):
    """``Discrete(8)``: the line state (perception.py), 0 far left ... 3 middle ... 7 lost."""

    name = "state"

    def camera_space(self):
        return spaces.Discrete(NUM_STATES)

    def camera_size(self):
        return NUM_STATES

    def camera_batch(self):
        return self.frame.state.copy()

    def camera_single(self, i):
        return int(self.frame.state[i])

    def camera_encode(self, cam):
        """One-hot x 255."""
        out = np.zeros((len(cam), NUM_STATES), np.uint8)
        out[np.arange(len(cam)), cam] = 255
        return out


class RowObservation(Observation):
    """``Box(0, 255, (W*3,), uint8)``: the raw camera row as the bytes of /camera/image_raw."""

    name = "row"

    def camera_space(self):
        return spaces.Box(0, 255, (self.width * 3,), np.uint8)

    def camera_size(self):
        return self.width

    def camera_batch(self):
        return np.repeat(self.row(self.frame), 3, axis=1)

    def camera_single(self, i):
        return np.repeat(self.row(self.frame)[i], 3)


class RowsObservation(Observation):
    """``Box(0, 255, (k*W*3,), uint8)``: the last k raw rows, oldest first; after a reset all k
    are the first frame."""

    name = "rows"

    def __init__(self, n, width, k, wheel_max):
        self.stack = np.zeros((n, k, width), np.uint8)      # last k grey rows, oldest first
        super().__init__(n, width, k, wheel_max)

    def reset(self, idx, frame):
        super().reset(idx, frame)
        self.stack[idx] = self.row(frame)[idx, None, :]

    def step(self, frame, wheels):
        super().step(frame, wheels)
        st = self.stack
        if self.k > 1:
            st[:, :-1] = st[:, 1:]
        st[:, -1] = self.row(frame)

    def camera_space(self):
        return spaces.Box(0, 255, (self.k * self.width * 3,), np.uint8)

    def camera_size(self):
        return self.k * self.width

    def camera_batch(self):
        return np.repeat(self.stack.reshape(self.n, -1), 3, axis=1)

    def camera_single(self, i):
        return np.repeat(self.stack[i].ravel(), 3)


_OBSERVATIONS = {"state": StateObservation, "row": RowObservation, "rows": RowsObservation}


def observation(obs: str, n: int, width: int, k: int = 1,
                wheel_max: float | None = None) -> Observation:
    """The observation ``obs`` of N robots (k rows for ``rows``; wheel speeds up to
    ``wheel_max`` included when given)."""
    if obs not in _OBSERVATIONS:
        raise ValueError(f"obs must be one of {OBS_MODES}, not {obs!r}")
    if int(k) < 1:
        raise ValueError(f"k (rows stacked) must be at least 1, not {k}")
    return _OBSERVATIONS[obs](n, width, int(k) if obs == "rows" else 1, wheel_max)


# -- actions -------------------------------------------------------------------------------------


class ActionMode:
    """How a learner's actions become wheel speeds (N, 2) in rad/s (right, left)."""

    name = ""
    learns_speed = True
    discrete = True

    def __init__(self, cfg: SimConfig, n: int):
        self.cfg = cfg.actions
        self.max = cfg.physics.max_wheel_speed
        self.n = n

    @property
    def size(self) -> int:
        """Number of discrete actions."""
        if not hasattr(self, "_size"):
            self._size = int(self.space.n)
        return self._size

    def reset(self, idx) -> None:
        """Robots ``idx`` start a new episode."""

    def check(self, actions, ranged: bool = True) -> np.ndarray:
        """The N actions as a contiguous int64 array (the caller's own when it is one: read,
        never written); ValueError when one is outside the space (``ranged=False``: whole
        numbers, N of them, range not checked: for a caller that checks it before using them)."""
        if (self.n == 1 and isinstance(actions, (int, np.integer))
                and not isinstance(actions, (bool, np.bool_))
                and 0 <= actions < self.size):   # one env's step: the common case, kept short
            return np.array([actions], dtype=np.int64)
        raw = np.asarray(actions)
        if raw.dtype.kind not in "iu" or raw.size != self.n:   # 3.7 is no action: not truncated
            raise ValueError(f"actions must be {self.n} whole number(s) 0-{self.size - 1}, "
                             f"got {actions!r}")
        a = np.ascontiguousarray(raw, dtype=np.int64).reshape(self.n)
        if ranged and (a.view(np.uint64) >= self.size).any():   # negatives wrap to >= 2^63
            raise ValueError(f"actions must be 0-{self.size - 1}, got {actions}")
        return a

    def wheels(self, actions: np.ndarray, stop: np.ndarray | None = None) -> np.ndarray:
        """Wheel speeds of checked actions; robots in ``stop`` get (0, 0)."""
        w = np.clip(self.command(actions), 0.0, self.max)
        if stop is not None and stop.any():
            w[stop] = 0.0
        return w

    def command(self, actions: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class SteerActions(ActionMode):
    """``Discrete(7)``: the original's steering actions at the fixed base speed (actions.py)."""

    name = "steer"
    learns_speed = False

    def __init__(self, cfg, n):
        super().__init__(cfg, n)
        self.space = spaces.Discrete(NUM_ACTIONS)
        self.table = wheel_table(self.cfg)
        self._clamped = np.clip(self.table, 0.0, self.max)   # once, not at every step

    def command(self, actions):
        return self.table[actions]

    def wheels(self, actions, stop=None):
        if stop is not None and stop.any():
            actions = np.where(stop, STOP, actions)
        return self._clamped[actions]


class SteerSpeedActions(ActionMode):
    """``Discrete(21)``: action = 3 x steering (0-6 as ``steer``) + speed change (0 slower,
    1 keep, 2 faster by ``speed_step``); each robot's base speed starts at ``speed``."""

    name = "steer-speed"

    def __init__(self, cfg, n):
        super().__init__(cfg, n)
        self.space = spaces.Discrete(NUM_ACTIONS * len(SPEED_CHANGES))
        self.speed = np.full(n, min(self.cfg.speed, self.max))
        c = self.cfg
        # turn offset per unit of base speed, of steering actions 0-6
        unit = np.array([1 / c.sharp_divisor, 1 / c.middle_divisor, 1 / c.slight_divisor, 0.0])
        self.offset = np.concatenate([unit, -unit[2::-1]])
        self.change = np.array(SPEED_CHANGES) * c.speed_step

    def reset(self, idx):
        self.speed[idx] = min(self.cfg.speed, self.max)

    def command(self, actions):
        steer, change = np.divmod(actions, len(SPEED_CHANGES))
        self.speed = np.clip(self.speed + self.change[change], 0.0, self.max)
        d = self.speed * self.offset[steer]
        return np.stack([self.speed + d, self.speed - d], axis=1)


class WheelActions(ActionMode):
    """``Box(0, max_wheel_speed, (2,), float32)``: the two wheel speeds (right, left)."""

    name = "wheels"
    discrete = False

    def __init__(self, cfg, n):
        super().__init__(cfg, n)
        self.space = spaces.Box(0.0, self.max, (2,), np.float32)

    @property
    def size(self) -> int:
        raise ValueError("actions='wheels' is continuous: it has no number of actions")

    def check(self, actions, ranged: bool = True):
        """The N pairs of wheel speeds as float64 (N, 2); ValueError when one is not finite
        (``ranged`` is the discrete modes': wheel speeds are clamped, not refused)."""
        a = np.asarray(actions, dtype=np.float64)
        if a.size != 2 * self.n:
            raise ValueError(f"actions must be {self.n} pair(s) of wheel speeds, got shape "
                             f"{np.shape(actions)}")
        a = a.reshape(self.n, 2)
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:    # name the robots, not the whole array: one line for any N
            raise ValueError(f"wheel speeds must be finite: robot(s) {bad[:5].tolist()}"
                             f"{' ...' if bad.size > 5 else ''} got {a[bad[0]].tolist()}")
        return a

    def command(self, actions):
        return actions.copy()


class NormalisedWheelActions(WheelActions):
    """``Box(-1, 1, (2,), float32)``: the two wheel speeds (right, left) with -1 = stopped and
    1 = ``max_wheel_speed``, the symmetric, normalised Box that SB3's SAC and PPO expect (their
    Gaussian policies sample around 0); outside [-1, 1] is clamped, as ``wheels`` clamps."""

    name = "wheels-normalised"

    def __init__(self, cfg, n):
        super().__init__(cfg, n)
        self.space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    @property
    def size(self) -> int:
        raise ValueError("actions='wheels-normalised' is continuous: it has no number of actions")

    def command(self, actions):
        return (np.clip(actions, -1.0, 1.0) + 1.0) * (0.5 * self.max)


_ACTIONS = {"steer": SteerActions, "steer-speed": SteerSpeedActions, "wheels": WheelActions,
            "wheels-normalised": NormalisedWheelActions}


def action_mode(cfg: SimConfig, n: int = 1) -> ActionMode:
    """The action mode ``cfg.actions.actions`` of N robots."""
    return _ACTIONS[cfg.actions.actions](cfg, n)


# -- rewards -------------------------------------------------------------------------------------


class RewardMode:
    """The reward of each robot's step (arrays over N robots)."""

    def __init__(self, cfg: RewardConfig, n: int):
        self.cfg = cfg
        self.n = n

    def reset(self, idx, sim) -> None:
        """Robots ``idx`` start a new episode."""

    def rewards(self, frame, sim) -> np.ndarray:
        raise NotImplementedError


class TableReward(RewardMode):
    """The original's: the reward of the new line state (RewardConfig.line_rewards)."""

    def rewards(self, frame, sim):
        return frame.reward


class ProgressReward(RewardMode):
    """``progress_per_metre`` x metres along the line this step, minus ``lost_penalty`` when the
    line is lost."""

    def __init__(self, cfg, n):
        super().__init__(cfg, n)
        self.last = np.zeros(n)

    def reset(self, idx, sim):
        self.last[idx] = sim.progress[idx]

    def rewards(self, frame, sim):
        r = (sim.progress - self.last) * self.cfg.progress_per_metre
        self.last[:] = sim.progress
        return r - np.where(frame.lost, self.cfg.lost_penalty, 0.0)


_REWARDS = {"table": TableReward, "progress": ProgressReward}


def reward_mode(cfg: RewardConfig, n: int = 1) -> RewardMode:
    return _REWARDS[cfg.reward](cfg, n)


# The typed config declares the modes' names (config.OBS_MODES, ...); each is implemented here.
if (tuple(_OBSERVATIONS), tuple(_ACTIONS), tuple(_REWARDS)) != (OBS_MODES, ACTION_MODES,
                                                               REWARD_MODES):
    raise ImportError("world/modes.py's tables must implement exactly config's mode names")
