"""Q-learning on the embedded simulator: the original's loop, with N robots learning in parallel.

One step per camera frame: choose an action epsilon-greedily from the current line state, drive
for one frame, read the new state and its reward, update the table. An episode ends when the
line is lost (the robot is stopped and reset to the start pose) or at the step limit. Epsilon is
fixed per episode: ``0.01 + 0.99 exp(-0.001 episode)``.

With ``num_robots = 1`` this is exactly the sequential algorithm. With N robots each runs its own
episodes on the shared table; episode numbers (and so epsilon) are handed out in order as
episodes start, and the N updates of a step are applied in robot order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from linefollow.config import QLearningConfig, SimConfig
from linefollow.engines.core.simulator import Simulator
from linefollow.learners.qtable import QTable
from linefollow.records.metrics import (
    EpisodeRow as Episode,  # one episodes.csv schema for every learner
)
from linefollow.records.metrics import csv_text
from linefollow.world.actions import NUM_ACTIONS, STOP
from linefollow.world.track import Track


@dataclass
class TrainResult:
    table: QTable
    episodes: list[Episode] = field(default_factory=list)
    steps: int = 0
    wall_time_s: float = 0.0
    sim_time_s: float = 0.0
    distance_m: float = 0.0
    interrupted: bool = False
    started: float = 0.0      # perf_counter at the start of learning (wall_time_s counts from it)
    metrics: object = None    # a metrics.Metrics that gets every finished episode, or None

    def records(self) -> dict:
        """Figures of the run in physical units (the original's 'distance' and 'm/s' were not)."""
        return {
            "learning_time_s": round(self.wall_time_s, 3),
            "episodes": len(self.episodes),
            "steps": self.steps,
            "simulated_time_s": round(self.sim_time_s, 3),
            "distance_m": round(self.distance_m, 3),
            "mean_speed_m_per_s": round(self.distance_m / self.sim_time_s, 4) if self.sim_time_s else 0.0,
            "steps_per_second": round(self.steps / self.wall_time_s) if self.wall_time_s else 0,
            "interrupted": self.interrupted,
        }

    def episodes_csv(self) -> str:
        return csv_text(self.episodes)


# Exploration draws come in chunks per episode so that the compiled path and this reference loop
# consume one random stream identically: per step t, u[t] < epsilon explores with action k[t].
DRAW_CHUNK = 4096


def draw(rng: np.random.Generator, count: int,
         num_actions: int = NUM_ACTIONS) -> tuple[np.ndarray, np.ndarray]:
    """``count`` exploration numbers: (uniform in [0, 1) against epsilon, a random action).
    Every form of the Q-learning loop draws them this way, so one seed gives one table."""
    return rng.random(count), rng.integers(0, num_actions, size=count)


class LineTask:
    """What the original's learner sees and does: the 8 line states and their reward table, the
    7 steering actions at the fixed speed. ``agents.qspeed.SpeedLearner`` is another such task."""

    num_actions = NUM_ACTIONS
    stop = STOP

    def __init__(self, sim: Simulator, cfg: QLearningConfig):
        self.sim, self.cfg = sim, cfg

    def new_table(self, alpha: float, gamma: float) -> QTable:
        return QTable(alpha=alpha, gamma=gamma)

    def starts(self, rng: np.random.Generator, count: int):
        return _start_poses(self.sim, self.cfg, rng, count)

    def reset(self, idx, frame) -> np.ndarray:
        return frame.state

    def wheels(self, action: np.ndarray) -> np.ndarray:
        return self.sim.wheels[action]

    def observe(self, frame):
        return frame.state, frame.reward, frame.lost


def train_qlearning(track: Track, cfg: QLearningConfig = QLearningConfig(),
                    sim_cfg: SimConfig | None = None, seed: int = 0, num_robots: int = 1,
                    on_episode=None, backend: str | None = None, task=None,
                    metrics=None) -> TrainResult:
    """Learn a Q-table; Ctrl-C ends learning early and returns what was learned so far.

    ``on_episode(episode, result)`` is called after every finished episode (progress display);
    ``metrics`` (a ``metrics.Metrics``) logs every episode.
    ``task(sim)`` makes what the learner sees and does (default ``LineTask``, the original's);
    another task runs on the numpy loop, never the fused kernel.
    """
    if cfg.episodes < 1:
        raise ValueError("episodes must be at least 1")
    if cfg.max_steps < 1:
        raise ValueError("max_steps must be at least 1")
    sim = Simulator(track, num_robots, sim_cfg, max_steps=cfg.max_steps, backend=backend)
    fused = sim.fused_ok and task is None
    task = LineTask(sim, cfg) if task is None else task(sim)
    table = task.new_table(cfg.alpha, cfg.gamma)
    result = TrainResult(table, metrics=metrics)
    rng = np.random.default_rng(seed)                       # exploration
    start_rng = np.random.default_rng([seed, 1])            # start poses, independent stream
    if fused:
        _compile_kernels(sim, table)   # the first call compiles: keep it out of the timing
    result.started = time.perf_counter()
    try:
        if fused:
            _run_compiled(sim, table, cfg, rng, start_rng, result, on_episode)
        else:
            _run_reference(sim, table, cfg, rng, start_rng, result, on_episode, task)
    except KeyboardInterrupt:
        result.interrupted = True
        result.wall_time_s = time.perf_counter() - result.started
    # else: the last finished episode set wall_time_s, the figure the progress line showed
    return result


def _start_poses(sim: Simulator, cfg: QLearningConfig, start_rng, count: int):
    return sim.random_start_poses(start_rng, count) if cfg.random_start else None


def _finish(sim: Simulator, i: int, episode: int, epsilon: float, ret: float, lost: bool,
            result: TrainResult, on_episode) -> None:
    steps = int(sim.steps[i])
    ep = Episode(episode, epsilon, steps, ret, float(sim.progress[i]), sim.laps_of(i),
                 "lost" if lost else "truncated", env=i, step=result.steps + steps)
    result.episodes.append(ep)
    result.steps += ep.steps
    result.sim_time_s += float(sim.sim_time[i])
    result.distance_m += float(sim.odometer[i])
    result.wall_time_s = time.perf_counter() - result.started
    if result.metrics is not None:
        result.metrics.episode(ep, result.wall_time_s)
    if on_episode is not None:
        on_episode(ep, result)


def _run_reference(sim, table, cfg, rng, start_rng, result, on_episode, task) -> None:
    """The algorithm over N robots in numpy, the reference for the compiled path."""
    n = sim.n
    frame = sim.reset(poses=task.starts(start_rng, n))
    state = task.reset(np.arange(n), frame).copy()
    episode = np.arange(n)                                   # episode each robot is running
    epsilon = np.array([cfg.epsilon(int(e)) for e in episode])
    ret = np.zeros(n)
    u = np.zeros((n, DRAW_CHUNK))
    k = np.zeros((n, DRAW_CHUNK), dtype=np.int64)
    pos = np.zeros(n, dtype=np.int64)
    avail = np.zeros(n, dtype=np.int64)
    rows = np.arange(n)
    next_episode = n
    while len(result.episodes) < cfg.episodes:
        active = episode < cfg.episodes
        for i in np.flatnonzero(active & (pos >= avail)):
            count = min(cfg.max_steps - int(sim.steps[i]), DRAW_CHUNK)
            u[i, :count], k[i, :count] = draw(rng, count, task.num_actions)
            pos[i], avail[i] = 0, count
        explore = u[rows, pos] < epsilon
        action = np.where(explore, k[rows, pos], table.greedy(state))
        action = np.where(active, action, task.stop)
        pos += 1
        frame = sim.step_wheels(task.wheels(action))
        new_state, reward, lost = task.observe(frame)
        table.update(state[active], action[active], reward[active], new_state[active],
                     lost[active])
        ret += reward
        state = new_state.copy()
        done = (frame.lost | frame.truncated) & active
        if done.any():
            idx = np.flatnonzero(done)
            for i in idx:
                _finish(sim, int(i), int(episode[i]), float(epsilon[i]), float(ret[i]),
                        bool(frame.lost[i]), result, on_episode)
                episode[i] = next_episode
                epsilon[i] = cfg.epsilon(next_episode)
                next_episode += 1
            ret[idx] = 0.0
            pos[idx] = avail[idx] = 0
            frame = sim.reset(idx, task.starts(start_rng, len(idx)))
            state[idx] = task.reset(idx, frame)[idx]


class RawDraws:
    """The exploration draws of the compiled loop as the generator's raw words, which the
    kernel turns into the numbers ``draw`` gives (``_kernels._qlearning_run``): one
    ``random_raw`` call instead of ``random`` and ``integers``: 24 us against 38 for the 3500
    draws of an episode of ``train --seed 0``.

    numpy's ``integers`` takes 32-bit halves, and a generator keeps an odd half for its next
    call: the raw words serve an even count from a generator holding no half (its state after
    ``default_rng`` and after every even count), else ``draw`` is used. So is a chunk the kernel
    hands back (a half numpy would have rejected), after the generator is wound back over it.
    """

    WRAP = 2 ** 128   # PCG64 advances modulo its period: advance(WRAP - n) goes back n words

    def __init__(self, rng: np.random.Generator, num_actions: int = NUM_ACTIONS):
        self.rng, self.num_actions = rng, num_actions
        bits = rng.bit_generator
        self._raw = getattr(bits, "random_raw", None) if type(bits).__name__ == "PCG64" else None
        self._whole = self._raw is not None and not bits.state["has_uint32"]
        # Lemire's method redraws x when x * A mod 2**32 < (2**32 - A) % A
        self.reject_below = np.uint64((2 ** 32 - num_actions) % num_actions)

    def raw(self, count: int) -> np.ndarray | None:
        """The raw words of ``count`` draws, or None where they must come from ``draw``."""
        if not self._whole or count % 2:
            return None
        return self._raw(count + count // 2)

    def give_back(self, raw: np.ndarray) -> None:
        """Wind the generator back over ``raw`` (the kernel found a rejected half in it)."""
        self.rng.bit_generator.advance(self.WRAP - len(raw))

    def drawn(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``draw``'s numbers, noting whether the generator now holds an odd half."""
        out = draw(self.rng, count, self.num_actions)
        self._whole = self._raw is not None and not self.rng.bit_generator.state["has_uint32"]
        return out


_NONE = np.zeros(0)
_NO_ACTIONS = np.zeros(0, dtype=np.int64)
_NO_RAW = np.zeros(0, dtype=np.uint64)


def _compile_kernels(sim, table) -> None:
    """Compile (or load from numba's cache) the kernels of the fused path: reset and episode."""
    sim.reset()
    sim.reset()   # a later reset renders only the reset robots: another kernel

    image = np.empty((1, sim.camera.shape[0] * sim.camera.shape[1]), dtype=np.uint8)
    # bound as ``_run_compiled`` calls it (loaded without numba's compiler set-up: _kernels.bind)
    sim._call("qlearning_run", (table.q, table.alpha, table.gamma, 1.0, _NONE, _NO_ACTIONS,
                                _NO_RAW, np.uint64(0), False, sim.default_start(), sim.wheels,
                                sim.rewards, 1, 3, *sim._kargs, image, sim._scratch[0]))


def _run_compiled(sim, table, cfg, rng, start_rng, result, on_episode) -> None:
    """One robot, each episode run inside the compiled kernel: same draws, same numbers. From
    the default start the kernel restarts the robot itself (a Python reset took 40 us)."""
    draws = RawDraws(rng)
    image = np.empty((1, sim.camera.shape[0] * sim.camera.shape[1]), dtype=np.uint8)
    start = sim.default_start()
    scene = (*sim._kargs, image, sim._scratch[0])

    def chunk(epsilon, u, k, raw, restart, state):
        return sim._call("qlearning_run", (
            table.q, table.alpha, table.gamma, epsilon, u, k, raw, draws.reject_below, restart,
            start, sim.wheels, sim.rewards, int(cfg.max_steps), state, *scene))

    for episode in range(cfg.episodes):
        epsilon = float(cfg.epsilon(episode))
        restart = not cfg.random_start
        state = 0 if restart else int(sim.reset(poses=_start_poses(sim, cfg, start_rng, 1)).state[0])
        ret = 0.0
        end = 0
        while end == 0:
            count = min(cfg.max_steps - (0 if restart else int(sim.steps[0])), DRAW_CHUNK)
            raw = draws.raw(count)
            if raw is not None:
                _, end, r, state = chunk(epsilon, _NONE, _NO_ACTIONS, raw, restart, state)
                if end == 3:       # a half numpy would have redrawn: numpy draws this chunk
                    draws.give_back(raw)
                    raw = None
            if raw is None:
                _, end, r, state = chunk(epsilon, *draws.drawn(count), _NO_RAW, restart, state)
            restart = False
            ret += r
        _finish(sim, 0, episode, epsilon, ret, end == 1, result, on_episode)
