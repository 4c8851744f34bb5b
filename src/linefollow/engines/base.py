"""What every engine does the same way, whatever simulates the robots: start poses drawn from
the track, the steering actions as wheel speeds, and the check of a wheel command."""

from __future__ import annotations

import numpy as np

from linefollow.engines.frame import Frame
from linefollow.world.track import Pose, Track


class Engine:
    """The part of an engine's interface that is the same in every engine. A subclass sets
    ``track``, ``n`` (robots) and ``wheels`` (the wheel speeds of each steering action), and
    implements ``reset`` and ``step_wheels``."""

    track: Track
    n: int
    wheels: np.ndarray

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
