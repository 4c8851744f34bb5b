"""The ROS nodes' numeric options, typed and range-checked like the core's config.

Each is an option (``--watchdog 0.3``) and, when not given, the node's private parameter
(``_watchdog:=0.3``, ``<param name="watchdog" .../>``). A value that is not a number, not finite
or out of range is one error line (``ConfigError``), never a traceback.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from linefollow.config import ConfigError, PhysicsConfig, _Checked, _f

# option -> default (the original's names, relative so that namespaces work), each also read as
# the private ROS parameter ~name. The command line (cli.py) and the nodes' options
# (node.NodeOptions, simnode.SimOptions) take their defaults from here.
AGENT_PARAMS = {
    "image_topic": "camera/image_raw",
    "cmd_topic": "cmd_vel",
    "set_model_state": "gazebo/set_model_state",
    "model_name": "three_pi",
    "reference_frame": "world",
    "twist": "wheels",
    "reset": "service",
    "joint_states_topic": "joint_states",
}
SIM_PARAMS = {
    "image_topic": "camera/image_raw",
    "cmd_topic": "cmd_vel",
    "odom_topic": "odom",
    "set_model_state": "gazebo/set_model_state",
    "reset_world": "gazebo/reset_world",
    "model_name": "three_pi",
    "encoding": "rgb8",
    "twist": "wheels",
    "joint_states_topic": "joint_states",
}
# The wheel joints in sensor_msgs/JointState (right, left), as a Gazebo joint state publisher
# names them for this robot.
WHEEL_JOINTS = ("right_wheel_joint", "left_wheel_joint")


def _twist_scale():
    """The field both nodes share (declared once)."""
    return _f(1.0, "diff-drive only: factor on forward speed and turn rate (e.g. 0.35 for a "
              "TurtleBot3's 0.22 m/s)", 1e-6, 1e3)


@dataclass(frozen=True)
class AgentNumbers(_Checked):
    twist_scale: float = _twist_scale()
    watchdog: float = _f(0.5, "stop the robot when no valid frame came for this many wall seconds "
                         "(0: off)", 0.0, 3600.0)
    settle_frames: int = _f(0, "extra frames skipped after each reset", 0, 10**6)
    # Long enough for a simulator's first start on a fresh install, which compiles its kernels
    # first (about 30 s on a 2-core EPYC, more on a busy one); the wait says so every few seconds.
    service_timeout: float = _f(180.0, "seconds to wait for the reset service and the command "
                                "subscriber", 0.0, 3600.0)
    # The simulator's motor saturation (declared once, in PhysicsConfig) is the default limit.
    max_wheel_speed: float = _f(PhysicsConfig().max_wheel_speed, "largest wheel speed ever "
                                "published [rad/s]; larger ones are clamped, non-finite ones "
                                "become a stop", 1e-3, 1e4)


# Lock-step under load: an agent still connected but slow to answer (a busy machine) is waited
# for this long past --lockstep-timeout, so that the answer to a frame is never taken as the
# next frame's; likewise a frame waits this long for its encoder reading.
LOCKSTEP_PATIENCE_S = 120.0


@dataclass(frozen=True)
class SimNumbers(_Checked):
    twist_scale: float = _twist_scale()
    lockstep_timeout: float = _f(1.0, "lock-step: wall seconds to wait for the command answering "
                                 "a frame (longer while the agent is still connected)", 0.0, 3600.0)
    real_time_factor: float = _f(0.0, "with sim time: simulated seconds per wall second (0: as "
                                 "fast as the agent answers)", 0.0, 1e6)


def fields(cls) -> list[dataclasses.Field]:
    return list(dataclasses.fields(cls))


def as_number(name: str, value, typ):
    """``value`` (an option, or a parameter of any type) as ``typ``, or one clear error."""
    what = f"~{name} / --{name.replace('_', '-')}"
    if isinstance(value, bool):
        raise ConfigError(f"{what}: expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ConfigError(f"{what} = {value} is not finite")
    if typ is int:
        if x != int(x):
            raise ConfigError(f"{what}: expected a whole number, got {value!r}")
        return int(x)
    return x


def check_given(cls, args) -> None:
    """The numbers of ``cls`` given on the command line, checked before any master is asked
    (``numbers`` checks them again with the parameters)."""
    vals = {}
    for f in fields(cls):
        given = getattr(args, f.name, None)
        if given is not None:
            vals[f.name] = as_number(f.name, given, int if f.type in (int, "int") else float)
    cls(**vals)


def numbers(cls, rospy, args):
    """An instance of ``cls`` from the options given, else the private parameters, else the
    defaults; every value checked."""
    from linefollow.ros.rosutil import param

    vals = {}
    for f in fields(cls):
        typ = int if f.type in (int, "int") else float
        vals[f.name] = as_number(f.name, param(rospy, f.name, getattr(args, f.name, None),
                                               f.default), typ)
    return cls(**vals)
