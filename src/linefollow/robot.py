"""The three_pi robot: differential-drive kinematics over arrays of N robots.

Commands are the original motor plugin's: ``(linear.x, linear.y)`` of a ``geometry_msgs/Twist``
are the **right** and **left** wheel speeds in rad/s. So ``right > left`` turns left (CCW)::

    v     = r (right + left) / 2        forward speed [m/s]
    omega = r (right - left) / b        turn rate [rad/s], counter-clockwise positive

with wheel radius r = 0.04 m and wheel separation b = 0.168 m.
"""

from __future__ import annotations

import numpy as np

from .config import RobotConfig


def body_velocity(cfg: RobotConfig, right: np.ndarray, left: np.ndarray):
    """Forward speed [m/s] and turn rate [rad/s] of wheel speeds in rad/s."""
    v = cfg.wheel_radius * (right + left) / 2.0
    omega = cfg.wheel_radius * (right - left) / cfg.wheel_separation
    return v, omega


def integrate(x, y, yaw, v, omega, dt: float):
    """Exact motion at constant (v, omega) for ``dt`` seconds: an arc, or a straight line."""
    turn = omega * dt
    straight = np.abs(turn) < 1e-9
    safe = np.where(straight, 1.0, omega)
    yaw1 = yaw + turn
    nx = np.where(straight, x + v * dt * np.cos(yaw), x + v / safe * (np.sin(yaw1) - np.sin(yaw)))
    ny = np.where(straight, y + v * dt * np.sin(yaw), y - v / safe * (np.cos(yaw1) - np.cos(yaw)))
    yaw1 = (yaw1 + np.pi) % (2 * np.pi) - np.pi
    return nx, ny, yaw1
