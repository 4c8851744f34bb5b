"""Message <-> numpy conversions of the ROS layer, without rospy (also used for bags).

* :func:`image_row` turns a ``sensor_msgs/Image`` (any object with its fields: rospy's class,
  rosbags' dataclass, a test double) into the row perception reads, validating everything;
* :func:`wheel_velocities` reads the two wheel joints' velocities from a
  ``sensor_msgs/JointState`` (what Gazebo's joint state publisher sends, and ``ros sim``);
* :class:`TwistConvention` maps wheel speeds to a ``geometry_msgs/Twist``'s numbers and back:
  ``wheels`` is the original motor plugin's (``linear.x`` = right wheel, ``linear.y`` = left wheel,
  rad/s), ``diff-drive`` the standard one (``linear.x`` m/s forward, ``angular.z`` rad/s CCW).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from linefollow.config import RobotConfig
from linefollow.world import perception

# encoding -> (channels, index of R, G, B in a pixel or None for grey)
ENCODINGS = {
    "mono8": (1, None),
    "8UC1": (1, None),
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
}


class MalformedImage(ValueError):
    """A message that does not describe a valid 8-bit image; ``kind`` groups the log-once key."""

    def __init__(self, kind: str, detail: str):
        super().__init__(detail)
        self.kind = kind


def image_row(msg) -> np.ndarray:
    """The middle row of an Image message: (W,) uint8 for grey, (W, 3) RGB for colour."""
    enc = str(msg.encoding)
    if enc not in ENCODINGS:
        raise MalformedImage(f"encoding:{enc}", f"unsupported encoding {enc!r} (use one of "
                             f"{', '.join(ENCODINGS)})")
    channels, order = ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h < 1 or w < 1:
        raise MalformedImage("size", f"image of {w} x {h} pixels")
    if step < w * channels:
        raise MalformedImage("step", f"step {step} < width {w} x {channels} bytes ({enc})")
    data = msg.data
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, (bytes, bytearray, memoryview)) \
        else np.asarray(data, dtype=np.uint8).ravel()
    if buf.size != step * h:
        raise MalformedImage("data", f"{buf.size} data bytes, expected step {step} x height {h} "
                             f"= {step * h}")
    start = (h // 2) * step
    row = buf[start:start + w * channels]
    if channels == 1:
        return row
    row = row.reshape(w, channels)
    return row[:, list(order)]


class MalformedJointState(ValueError):
    """A JointState without finite velocities of both wheel joints."""


def wheel_velocities(msg, joints: tuple[str, str]) -> np.ndarray:
    """(right, left) in rad/s: the velocities of ``joints`` in a JointState message."""
    names = [str(n) for n in msg.name]
    velocity = list(msg.velocity)
    if len(velocity) != len(names):
        raise MalformedJointState(f"{len(names)} joint names but {len(velocity)} velocities")
    missing = [j for j in joints if j not in names]
    if missing:
        raise MalformedJointState(f"no joint {', '.join(missing)} (names: {names})")
    out = np.array([velocity[names.index(j)] for j in joints], dtype=np.float64)
    if not np.isfinite(out).all():
        raise MalformedJointState(f"non-finite wheel velocities {out.tolist()}")
    return out


def row_state(row: np.ndarray) -> int:
    """The line state of a row from :func:`image_row` (perception, exactly)."""
    return int(perception.states_from_mask(perception.segment(row, channel_axis=row.ndim == 2)))


def row_grey(row: np.ndarray) -> np.ndarray:
    """(W,) grey of a row: the brightest channel, so grey <= 50 exactly where every channel is."""
    return row if row.ndim == 1 else row.max(axis=-1)


def image_state(msg) -> int:
    return row_state(image_row(msg))


# -- Twist conventions ---------------------------------------------------------------------------

CONVENTIONS = ("wheels", "diff-drive")


@dataclass(frozen=True)
class TwistConvention:
    """How wheel speeds (right, left) in rad/s travel in a Twist."""

    name: str = "wheels"
    robot: RobotConfig = RobotConfig()
    scale: float = 1.0   # diff-drive only: factor on the forward speed and turn rate

    def __post_init__(self):
        if self.name not in CONVENTIONS:
            raise ValueError(f"twist convention must be one of {CONVENTIONS}, not {self.name!r}")

    def to_twist(self, right: float, left: float) -> tuple[float, float, float]:
        """(linear.x, linear.y, angular.z) for wheel speeds in rad/s."""
        if self.name == "wheels":
            return float(right), float(left), 0.0
        r, b = self.robot.wheel_radius, self.robot.wheel_separation
        v = r * (right + left) / 2.0
        omega = r * (right - left) / b
        return self.scale * v, 0.0, self.scale * omega

    def to_wheels(self, lin_x: float, lin_y: float, ang_z: float) -> tuple[float, float]:
        """Wheel speeds (right, left) in rad/s that a Twist asks for."""
        if self.name == "wheels":
            return float(lin_x), float(lin_y)
        r, b = self.robot.wheel_radius, self.robot.wheel_separation
        v, omega = lin_x / self.scale, ang_z / self.scale
        return (v + omega * b / 2.0) / r, (v - omega * b / 2.0) / r


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about +z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
