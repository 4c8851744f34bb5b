"""What a step of any engine returns: ``Frame``, arrays over the N robots it simulates."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Frame:
    """What the N robots see after a step or reset (arrays over robots)."""

    image: np.ndarray       # (N, H, W) uint8 grey camera images
    state: np.ndarray       # (N,) int64 line states 0-7
    reward: np.ndarray      # (N,) float64 reward of the new state
    lost: np.ndarray        # (N,) bool, line lost: the episode terminates
    truncated: np.ndarray   # (N,) bool, step limit reached (and line not lost)
    # (N, 2) wheel speeds the encoders read after the step (right, left) [rad/s]; None where
    # nothing measures them (a kinematic robot, a ROS camera frame): the command is then all
    # the robot knows of its speed (modes.Observation).
    wheel_speeds: np.ndarray | None = None
    # (N,) where the robots are at this frame, as the compiled step writes them (the numbers
    # of ``Simulator.where``: copies, the simulator's own arrays move on): metres along the
    # line, cross-track error [m], whole laps; None where no compiled step made the frame (a
    # reset, the numpy backend, a ROS camera frame): ``Simulator.where`` gives them then.
    progress: np.ndarray | None = None
    cross_track: np.ndarray | None = None
    laps: np.ndarray | None = None
