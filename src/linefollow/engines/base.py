"""What every engine does the same way, whatever simulates the robots: start poses drawn from
the track, the steering actions as wheel speeds, and the check of a wheel command."""

from __future__ import annotations

import math

import numpy as np

from linefollow.engines.frame import Frame
from linefollow.world import perception
from linefollow.world.track import Pose, Track


class Engine:
    """The part of an engine's interface that is the same in every engine. A subclass sets
    ``track``, ``n`` (robots) and ``wheels`` (the wheel speeds of each steering action), and
    implements ``reset`` and ``step_wheels``."""

    track: Track
    n: int
    wheels: np.ndarray
    dt: float                # simulated seconds per step (one camera frame)
    steps: np.ndarray        # (N,) steps since each robot's reset
    progress: np.ndarray     # (N,) metres along the line since each robot's reset
    cross_track: np.ndarray  # (N,) signed distance to the line [m], left positive
    rewards: np.ndarray      # reward of each line state (world.modes)
    max_steps: int | None    # steps after which an episode is truncated (None: never)

    def random_start_poses(self, rng: np.random.Generator, count: int) -> list[Pose]:
        poses = self.track.start_poses
        return [poses[i] for i in rng.integers(0, len(poses), size=count)]

    def step(self, actions: np.ndarray) -> Frame:
        """Apply actions 0-7 (``world.actions``) for one frame."""
        return self.step_wheels(self.wheels[np.asarray(actions, dtype=np.int64)])

    def step_wheels(self, wheels: np.ndarray) -> Frame:
        raise NotImplementedError

    def wheel_command(self, wheels: np.ndarray) -> np.ndarray:
        """``wheels`` as the (N, 2) float64 array of wheel speeds (right = linear.x, left =
        linear.y) in rad/s that ``step_wheels`` takes; a ValueError for another shape."""
        wheels = np.asarray(wheels, dtype=np.float64)
        if wheels.shape != (self.n, 2):
            raise ValueError(f"expected wheel speeds of shape ({self.n}, 2), got {wheels.shape}")
        return wheels

    def _frame(self, image: np.ndarray, state: np.ndarray, step_taken: bool,
               encoders) -> Frame:
        """The frame of a camera image and its line states: the rewards, the robots that lost
        the line, and those that reached ``max_steps`` (on a step taken, never with the line
        lost: an episode ends one way)."""
        lost = state == perception.LOST
        if step_taken and self.max_steps is not None:
            truncated = (self.steps >= self.max_steps) & ~lost
        else:
            truncated = np.zeros(self.n, dtype=bool)
        return Frame(image, state, self.rewards[state], lost, truncated, encoders)

    # -- measurements ------------------------------------------------------------------------

    def where(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of every robot's progress [m] and cross-track error [m], and its whole laps
        (floor(progress / the line's length)); the core's compiled step computes the same."""
        progress = self.progress.copy()
        laps = np.floor(progress / self.track.line.length).astype(np.int64)
        return progress, self.cross_track.copy(), laps

    @property
    def laps(self) -> np.ndarray:
        """Whole laps driven since each robot's reset (progress along the line / its length)."""
        return np.floor(self.progress / self.track.length).astype(np.int64)

    def laps_of(self, i: int) -> int:
        """``laps[i]``, the same number, without making the array (a drive asks every frame)."""
        return math.floor(float(self.progress[i]) / self.track.length)

    @property
    def sim_time(self) -> np.ndarray:
        return self.steps * self.dt
