"""Q-learning one camera frame at a time: the learner a ROS node (or any frame source) drives.

``training.train_qlearning`` owns its simulator and loops over it. A ROS node does not: frames
arrive when they arrive, and the robot is reset by someone else. :class:`OnlineLearner` is the
same algorithm turned inside out: feed it each new line state, get the action to take next::

    learner = OnlineLearner(QLearningConfig(episodes=2000), seed=0)
    decision = learner.step(state)          # for every new frame
    if decision.end:                        # "lost" or "truncated": stop the robot and reset it
        ...
    if learner.done: ...                    # all episodes learned

Same rules as ``training`` (and so the same numbers for the same frames):

* epsilon is fixed per episode: ``QLearningConfig.epsilon(episode)``;
* exploration draws come from a numpy Generator in per-episode chunks of ``training.DRAW_CHUNK``
  (``rng.random``, ``rng.integers(0, 7)``), so a learner fed the simulator's frames reproduces
  ``train_qlearning(..., seed)`` exactly;
* nothing is updated before an episode's first action;
* the update is ``QTable.update``; the lost state is terminal;
* an episode ends when the line is lost or after ``max_steps`` steps (truncated: that last
  transition is bootstrapped, the robot was still on the line).

After an episode has ended the learner waits for a frame that sees the line: the next episode
starts from the first non-lost state it is given (the frame after the reset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from linefollow.config import QLearningConfig, RewardConfig
from linefollow.learners.qlearning import DRAW_CHUNK, Episode, draw
from linefollow.learners.qtable import QTable
from linefollow.world.actions import STOP
from linefollow.world.perception import LOST


@dataclass
class Decision:
    action: int                 # 0-6 steering, 7 stop
    end: str | None = None      # "lost" / "truncated" when this frame ended an episode
    waiting: bool = False       # no episode running (lost line before an episode could start)


class OnlineLearner:
    def __init__(self, cfg: QLearningConfig = QLearningConfig(), table: QTable | None = None,
                 seed: int = 0, reward: RewardConfig | None = None):
        self.cfg = cfg   # its ranges (episodes, max_steps >= 1) are QLearningConfig's checks
        self.rewards = (reward or RewardConfig()).table()
        self.table = table if table is not None else QTable(alpha=cfg.alpha, gamma=cfg.gamma)
        self.rng = np.random.default_rng(seed)
        self.episodes: list[Episode] = []
        self.total_steps = 0
        self._running = False
        self._episode = 0            # number of the running (or next) episode
        self._epsilon = cfg.epsilon(0)
        self._steps = 0
        self._ret = 0.0
        self._prev: tuple[int, int] | None = None
        self._u = np.zeros(0)
        self._k = np.zeros(0, dtype=np.int64)
        self._pos = 0

    @property
    def done(self) -> bool:
        return len(self.episodes) >= self.cfg.episodes

    @property
    def running(self) -> bool:
        return self._running

    @property
    def episode(self) -> int:
        return self._episode

    @property
    def epsilon(self) -> float:
        return self._epsilon

    def step(self, state: int) -> Decision:
        """The next action for the new line state ``state`` (0-7); learns from the last one."""
        state = int(state)
        if not 0 <= state <= LOST:
            raise ValueError(f"line state must be 0-{LOST}, got {state}")
        if not self._running:
            if self.done or state == LOST:
                return Decision(STOP, waiting=True)
            self._start()
            return Decision(self._choose(state))
        s, a = self._prev
        r = float(self.rewards[state])
        lost = state == LOST
        self.table.update(np.array([s]), np.array([a]), np.array([r]), np.array([state]),
                          np.array([lost]))
        self._ret += r
        self._steps += 1
        if lost:
            return Decision(STOP, end=self._finish("lost"))
        if self._steps >= self.cfg.max_steps:
            return Decision(STOP, end=self._finish("truncated"))
        return Decision(self._choose(state))

    def abort(self, why: str = "stalled") -> Episode | None:
        """End the running episode without learning from its pending transition (frames stopped)."""
        if not self._running:
            return None
        self._finish(why)
        return self.episodes[-1]

    # -- internals ---------------------------------------------------------------------------

    def _start(self) -> None:
        self._running = True
        self._epsilon = self.cfg.epsilon(self._episode)
        self._steps = 0
        self._ret = 0.0
        self._prev = None
        self._pos = len(self._u)     # draw a fresh chunk for the episode's first action

    def _choose(self, state: int) -> int:
        if self._pos >= len(self._u):
            count = min(self.cfg.max_steps - self._steps, DRAW_CHUNK)
            self._u, self._k = draw(self.rng, count)
            self._pos = 0
        u, k = self._u[self._pos], int(self._k[self._pos])
        self._pos += 1
        action = k if u < self._epsilon else int(self.table.greedy(np.array([state]))[0])
        self._prev = (state, action)
        return action

    def _finish(self, end: str) -> str:
        self.episodes.append(Episode(self._episode, self._epsilon, self._steps, self._ret,
                                     math.nan, 0, end, step=self.total_steps + self._steps))
        self.total_steps += self._steps
        self._episode += 1
        self._running = False
        self._prev = None
        self._u = np.zeros(0)
        self._k = np.zeros(0, dtype=np.int64)
        self._pos = 0
        return end
