"""The embedded simulator: N robots on one track, one batched core.

Every quantity is an array over the N robots; a single robot is N = 1. One call of ``step`` is one
camera frame: the wheel command is held for ``1 / camera.rate`` seconds, then each robot's camera
renders its row and perception reads the line state. Robots do not see each other.

The Gymnasium environments, the trainers, the evaluation and the ROS stand-in for Gazebo are all
thin layers over this class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels, perception, robot
from .actions import REWARDS, wheel_table
from .camera import Camera
from .config import SimConfig
from .track import BEYOND_ROAD, Pose, Track


@dataclass
class Frame:
    """What the N robots see after a step or reset (arrays over robots)."""

    image: np.ndarray       # (N, H, W) uint8 grey camera images
    state: np.ndarray       # (N,) int64 line states 0-7
    reward: np.ndarray      # (N,) float64 reward of the new state
    lost: np.ndarray        # (N,) bool, line lost: the episode terminates
    truncated: np.ndarray   # (N,) bool, step limit reached (and line not lost)


class Simulator:
    """Kinematic three_pi robots with one-row cameras on a track."""

    def __init__(self, track: Track, num_robots: int = 1, cfg: SimConfig | None = None,
                 max_steps: int | None = 3500, backend: str | None = None):
        if num_robots < 1:
            raise ValueError("num_robots must be at least 1")
        if not track.start_poses:
            raise ValueError(f"track {track.name} has no start pose")
        self.track = track
        self.cfg = cfg or SimConfig()
        self.n = num_robots
        self.camera = Camera(self.cfg.camera)
        self.wheels = wheel_table(self.cfg.actions)
        self.dt = 1.0 / self.cfg.camera.rate
        self.max_steps = max_steps
        if backend is None:
            backend = "numba" if _kernels.AVAILABLE else "numpy"
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba' or 'numpy', not {backend!r}")
        if backend == "numba" and not _kernels.AVAILABLE:
            raise ImportError("the numba backend needs numba: pip install 'linefollow[fast]'")
        self.backend = backend
        n = num_robots
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.yaw = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)     # steps since the robot's last reset
        self.progress = np.zeros(n)                  # metres along the line since the reset
        self.cross_track = np.zeros(n)               # signed distance to the line, left positive
        self.odometer = np.zeros(n)                  # metres driven since the reset
        self._s = np.zeros(n)                        # arc length of the nearest point on the line
        self._seg = np.zeros(n, dtype=np.int64)      # its segment: the hint for the next search
        self._window = 24                            # segments searched either side of the hint
        self._still = np.zeros((n, 2))
        self._kargs = self._kernel_args()

    # -- poses -------------------------------------------------------------------------------

    def reset(self, which: np.ndarray | None = None, poses: list[Pose] | None = None) -> Frame:
        """Put robots ``which`` (bool mask or indices; all when None) at ``poses``.

        Without poses every robot starts at the track's default start (its first start pose).
        Returns the frame the reset robots now see (other robots' entries are their current view).
        """
        idx = np.arange(self.n) if which is None else np.flatnonzero(
            np.asarray(which)) if np.asarray(which).dtype == bool else np.asarray(which, dtype=np.int64)
        if poses is None:
            poses = [self.track.start_poses[0]] * len(idx)
        if len(poses) != len(idx):
            raise ValueError(f"{len(idx)} robots to reset but {len(poses)} poses")
        self.x[idx] = [p.x for p in poses]
        self.y[idx] = [p.y for p in poses]
        self.yaw[idx] = [p.yaw for p in poses]
        self.steps[idx] = 0
        self.progress[idx] = 0.0
        self.odometer[idx] = 0.0
        s, d, seg = self.track.line.project(np.stack([self.x[idx], self.y[idx]], axis=1))
        self._s[idx], self.cross_track[idx], self._seg[idx] = s, d, seg
        return self._observe(step_taken=False, move=False)

    def random_start_poses(self, rng: np.random.Generator, count: int) -> list[Pose]:
        poses = self.track.start_poses
        return [poses[i] for i in rng.integers(0, len(poses), size=count)]

    # -- stepping ----------------------------------------------------------------------------

    def step(self, actions: np.ndarray) -> Frame:
        """Apply actions 0-7 (see ``actions``) for one frame."""
        return self.step_wheels(self.wheels[np.asarray(actions, dtype=np.int64)])

    def step_wheels(self, wheels: np.ndarray) -> Frame:
        """Apply wheel speeds (N, 2) in rad/s, columns (right = linear.x, left = linear.y)."""
        wheels = np.asarray(wheels, dtype=np.float64)
        if wheels.shape != (self.n, 2):
            raise ValueError(f"expected wheel speeds of shape ({self.n}, 2), got {wheels.shape}")
        if self.backend == "numba":
            return self._observe(step_taken=True, move=True, wheels=wheels)
        self._drive(wheels)
        self._project()
        return self._observe(step_taken=True)

    def _drive(self, wheels: np.ndarray) -> None:
        v, omega = robot.body_velocity(self.cfg.robot, wheels[:, 0], wheels[:, 1])
        self.x[:], self.y[:], self.yaw[:] = robot.integrate(self.x, self.y, self.yaw, v, omega,
                                                            self.dt)
        self.odometer += np.abs(v) * self.dt
        self.steps += 1

    def _project(self) -> None:
        """Where each robot is along the line: progress, cross-track, and the next search hint."""
        line = self.track.line
        s, d, seg = line.project(np.stack([self.x, self.y], axis=1), hint=self._seg,
                                 window=self._window)
        ds = s - self._s
        ds -= line.length * np.round(ds / line.length)   # across the start of the loop
        self.progress += ds
        self._s[:], self.cross_track[:], self._seg[:] = s, d, seg

    def _observe(self, step_taken: bool, move: bool = False, wheels=None) -> Frame:
        if self.backend == "numba":
            image, state = self._kernel_step(move, wheels)
        else:
            image = self.camera.render(self.track.floor, self.x, self.y, self.yaw)
            row = image[:, image.shape[1] // 2, :]
            state = perception.states_from_mask(perception.segment(row))
        lost = state == perception.LOST
        if step_taken and self.max_steps is not None:
            truncated = (self.steps >= self.max_steps) & ~lost
        else:
            truncated = np.zeros(self.n, dtype=bool)
        return Frame(image, state, REWARDS[state], lost, truncated)

    def _kernel_args(self):
        """The compiled kernels' view of this simulator (arrays shared, updated in place)."""
        cam, floor, line = self.camera, self.track.floor, self.track.line
        h, w = cam.shape
        robots = (self.x, self.y, self.yaw, self._seg, self._s, self.progress, self.cross_track,
                  self.odometer, self.steps)
        camera = (cam.ground_x, cam.ground_y, cam.hits.ravel(), (h // 2) * w, w,
                  w * (perception._BOUNDS_PERCENT / 100.0), np.uint8(perception.LINE_MAX),
                  perception.LOST, np.uint8(BEYOND_ROAD))
        tex = (floor.image, floor.x_min, floor.y_max, floor.texel)
        ln = (line.points, line.seg_dir, line.seg_len, line.s, line.length, self._window)
        return (self.dt, self.cfg.robot.wheel_radius, self.cfg.robot.wheel_separation,
                robots, camera, tex, ln)

    def _kernel_step(self, move: bool, wheels):
        h, w = self.camera.shape
        image = np.empty((self.n, h * w), dtype=np.uint8)
        state = np.empty(self.n, dtype=np.int64)
        kernel = _kernels.step_parallel if self.n >= _kernels.PARALLEL_FROM else _kernels.step_serial
        kernel(wheels if move else self._still, *self._kargs, move, image, state)
        return image.reshape(self.n, h, w), state

    # -- measurements ------------------------------------------------------------------------

    @property
    def laps(self) -> np.ndarray:
        """Whole laps driven since each robot's reset (progress along the line / its length)."""
        return np.floor(self.progress / self.track.length).astype(np.int64)

    @property
    def sim_time(self) -> np.ndarray:
        return self.steps * self.dt
