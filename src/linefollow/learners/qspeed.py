"""The original's speed learner, Speed_4 (``reinf_matrix_2.py`` + ``Bot_2.py``): ``--algo q-speed``.

Tabular Q-learning, as ``agents/qlearning.py`` and ``training.py`` (the same table update, the
same epsilon schedule and episode loop), over states that also say how fast the robot drives:

* 30 states: the 7 line states x 4 speed bins, ``state = 7 bin + line state``, the bins the
  quarters of ``[low, high]`` (20-40 rad/s: below 25, 30, 35, up to 40), plus 28 "lost" (the
  line is lost: terminal) and 29 "speed 0" (stopped);
* 10 actions: 0-6 the 7 steering actions at the current speed (the offsets of ``ActionConfig``
  scaled to it), 7 "slower" (both wheels -5 %), 8 stop, 9 "faster" (both wheels +5 %); slower and
  faster keep the last steering action. The speed stays within ``[low, high]`` while driving;
  from a stop, faster starts again at ``low``;
* reward of the new state: ``2 x`` the line state's reward (0 / -1 / -2 / -3, lost -1000) ``+ 1 x``
  the speed reward (bin 0-3: 0-3; stopped: -3);
* episodes of at most 100 steps, each from one of Speed_4's 4 start poses, chosen uniformly.

The original's defect, fixed: every steering function also called ``faster()`` (+5 % on both
wheels), so every steering action accelerated and only "slower" and stop could hold the speed
down. Here steering keeps the speed, and ``faster()`` is the action of its own that it was meant
to be (hence 10 actions, not Speed_4's 9).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError
from linefollow.config import SimConfig, SpeedQConfig
from linefollow.learners.qtable import QTable
from linefollow.world.actions import ACTION_NAMES, wheel_table
from linefollow.world.perception import LOST as LINE_LOST
from linefollow.world.track import Pose, Track

BINS = 4
STEER = 7                       # steering actions 0-6 (as the original's Q-learner)
SLOWER, HALT, FASTER = 7, 8, 9
NUM_ACTIONS = 10
LOST = STEER * BINS             # 28
STOPPED = LOST + 1              # 29
NUM_STATES = STOPPED + 1
NAMES = ACTION_NAMES[:STEER] + ("slower", "stop", "faster")

# Speed_4's random starts (x, y; yaw 0, facing +x), in the race_city world: (1) the outer line
# into the left hairpin, counter-clockwise; (2) the inner line in that hairpin; (3) the inner line
# in the big right "C", driven clockwise; (4) the outer line before it, driven clockwise. The
# world's floor has both lines, so on race_city and race_city_inner all four are used as they were.
SPEED4_POSES = (
    Pose(0.4132014349, -6.22487658223, 0.0, "straight line going into left curve"),
    Pose(0.930205421421, -5.77364575559, 0.0, "sharp left curve (inner line)"),
    Pose(1.1291, -3.3794, 0.0, "sharp right curve (inner line, clockwise)"),
    Pose(0.4132014349, -2.8994, 0.0, "straight line going into right curve (clockwise)"),
)


def start_poses(track: Track) -> list[Pose]:
    """Speed_4's 4 starts on the race_city floor; elsewhere 4 poses a quarter lap apart, the
    second and fourth facing the other way (as two of the original's were driven clockwise)."""
    if track.name.startswith("race_city"):
        return list(SPEED4_POSES)
    poses = []
    for k in range(4):
        (x, y), yaw = track.line.point_at(k * track.length / 4)
        yaw = float(yaw) + (math.pi if k % 2 else 0.0)
        poses.append(Pose(float(x), float(y), (yaw + math.pi) % (2 * math.pi) - math.pi,
                          f"quarter {k}" + (" (reversed)" if k % 2 else "")))
    return poses


class SpeedQTable(QTable):
    """The 30 x 10 table: line state x speed bin, lost, stopped; steering, slower, stop, faster."""

    shape = (NUM_STATES, NUM_ACTIONS)

    def greedy(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states)
        best = np.argmax(self.q[states], axis=-1)
        return np.where(states == LOST, HALT, best)

    def to_text(self) -> str:
        w = 15
        lines = ["state \\ action".ljust(22) + "".join(n.rjust(w) for n in NAMES)]
        for s in range(NUM_STATES):
            best = int(np.argmax(self.q[s])) if s != LOST else -1
            cells = [f"{self.q[s, a]:.2f}{'*' if a == best else ' '}".rjust(w)
                     for a in range(NUM_ACTIONS)]
            lines.append(state_name(s).ljust(22) + "".join(cells))
        lines.append("* = greedy action of the state; in state 28 (lost) the robot stops and is "
                     "reset.")
        return "\n".join(lines) + "\n"


def state_name(s: int) -> str:
    from linefollow.world.perception import STATE_NAMES

    if s == LOST:
        return "28 lost"
    if s == STOPPED:
        return "29 speed 0"
    return f"{s} {STATE_NAMES[s % STEER]}, bin {s // STEER}"


class SpeedLearner:
    """Speed_4's state machine over N robots: the speed each drives at, its last steering action.

    The learning loop (``training.train_qlearning(task=...)``) and the driving policy both use
    it: ``reset`` at an episode's start, ``wheels`` for the chosen actions (this updates the
    speed), ``observe`` for the new frame's states and rewards.
    """

    num_actions = NUM_ACTIONS
    stop = HALT

    def __init__(self, n: int, cfg: SpeedQConfig, sim_cfg: SimConfig, track: Track | None = None):
        self.cfg = cfg
        unit = dataclasses.replace(sim_cfg.actions, speed=1.0)
        self.unit = wheel_table(unit)             # wheel speeds of the steering actions at 1 rad/s
        self.rewards = sim_cfg.reward.table()
        self.speed = np.full(n, cfg.low)
        self.steer = np.full(n, 3, dtype=np.int64)
        self.poses = start_poses(track) if track is not None else []

    def new_table(self, alpha: float, gamma: float) -> SpeedQTable:
        return SpeedQTable(alpha=alpha, gamma=gamma)

    def starts(self, rng: np.random.Generator, count: int) -> list[Pose]:
        return [self.poses[i] for i in rng.integers(0, len(self.poses), size=count)]

    def reset(self, idx, frame) -> np.ndarray:
        self.speed[idx] = self.cfg.low
        self.steer[idx] = 3
        return self.states(frame.state)

    def wheels(self, action: np.ndarray) -> np.ndarray:
        """(N, 2) wheel commands of ``action``; the speed and steering they leave behind."""
        a = np.asarray(action, dtype=np.int64)
        c, sp = self.cfg, self.speed
        self.steer = np.where(a < STEER, a, self.steer)
        moving = sp > 0
        down = np.where(moving, np.maximum(sp * (1 - c.change), c.low), 0.0)
        sp = np.where(a == SLOWER, down, sp)
        sp = np.where(a == FASTER, np.where(moving, np.minimum(sp * (1 + c.change), c.high), c.low),
                      sp)
        self.speed = np.where(a == HALT, 0.0, sp)
        return self.speed[:, None] * self.unit[self.steer]

    def states(self, line: np.ndarray) -> np.ndarray:
        c = self.cfg
        frac = (self.speed - c.low) / (c.high - c.low)
        bins = np.clip(np.floor(frac * BINS), 0, BINS - 1).astype(np.int64)
        s = np.where(self.speed > 0, bins * STEER + np.minimum(line, STEER - 1), STOPPED)
        return np.where(line == LINE_LOST, LOST, s)

    def observe(self, frame):
        """(states, rewards, lost) of the frame the robots see after ``wheels``."""
        s = self.states(frame.state)
        bins = np.where(s < LOST, s // STEER, 0).astype(np.float64)
        speed_r = np.where(self.speed > 0, bins, self.cfg.stopped_reward)
        reward = self.cfg.line_weight * self.rewards[frame.state] + self.cfg.speed_weight * speed_r
        return s, reward, frame.lost


class SpeedQPolicy:
    """Greedy driving from a q-speed table, with the speed state machine of its training."""

    name = "q-speed"

    def __init__(self, table: SpeedQTable, cfg: SpeedQConfig, sim_cfg: SimConfig):
        self.table = table
        self.learner = SpeedLearner(1, cfg, sim_cfg)

    def reset(self) -> None:
        self.learner.speed[:] = self.learner.cfg.low
        self.learner.steer[:] = 3

    def wheels(self, frame) -> np.ndarray:
        action = self.table.greedy(self.learner.states(frame.state))
        return self.learner.wheels(action)


def task(cfg: SpeedQConfig, sim_cfg: SimConfig, track: Track):
    """The ``task`` argument of ``training.train_qlearning`` for this learner."""
    return lambda sim: SpeedLearner(sim.n, cfg, sim_cfg, track)


def config_of(trained: dict) -> SpeedQConfig:
    """The SpeedQConfig a run's config.json records."""
    try:
        return SpeedQConfig(**trained.get("q_speed", {}))
    except TypeError as exc:
        raise LinefollowError(f"config.json: not a q-speed run's settings ({exc})") from None


def load_policy(path: Path, trained: dict, sim_cfg: SimConfig) -> SpeedQPolicy:
    return SpeedQPolicy(SpeedQTable.load(path), config_of(trained), sim_cfg)


def check_options(args) -> None:
    """q-speed has its own states and actions: refuse the modes of the other learners."""
    for opt in ("actions", "obs", "reward"):
        v = getattr(args, opt, None)
        if v is not None and v not in ("steer", "table", "original"):
            raise LinefollowError(f"--algo q-speed learns its own 30 line x speed states and 10 "
                                  f"actions (steering, slower, stop, faster): --{opt} {v} is not "
                                  "for it (use --algo double-dqn)")
