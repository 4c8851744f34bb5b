"""Every tunable number in one typed place.

Defaults are the original ReinforcementMatrix values (see README, "Mapping to the original").
Each field's ``metadata["help"]`` is the text the command line shows for it.
"""

from __future__ import annotations

from .errors import LinefollowError

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any


def _f(default: Any, help: str, lo: float | None = None, hi: float | None = None) -> Any:
    """A config field with its help text and the closed range of valid values."""
    return field(default=default, metadata={"help": help, "lo": lo, "hi": hi})


class ConfigError(LinefollowError):
    """An option value out of its valid range."""


class _Checked:
    """Rejects out-of-range values at construction, naming the field and its range."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
                rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
                raise ConfigError(f"{f.name.replace('_', '-')} = {v} is outside {rng}")


@dataclass(frozen=True)
class RobotConfig(_Checked):
    """The three_pi robot: geometry of the original URDF."""

    wheel_radius: float = _f(0.040, "wheel radius [m]", 1e-3, 1.0)
    wheel_separation: float = _f(0.168, "distance between the wheels [m]", 1e-3, 2.0)


@dataclass(frozen=True)
class CameraConfig(_Checked):
    """The one-row camera of the original world (pinhole, pitched at the floor)."""

    width: int = _f(50, "pixels in the row", 1, 4096)
    height: int = _f(1, "rows in the image", 1, 4096)
    hfov: float = _f(1.085595, "horizontal field of view [rad]", 0.01, 3.0)
    # pi/7 from the URDF plus the 3.4 deg nose-down rest tilt of the body on its caster.
    pitch: float = _f(math.pi / 7 + math.radians(3.4), "downward pitch of the optical axis [rad]", 0.01,
                      math.pi / 2)
    height_above_ground: float = _f(0.135, "optical centre above the floor [m]", 1e-3, 10.0)
    # Mount x = 0.08 m on the chassis, shifted forward by the body tilt: 0.087 m ahead of the axle.
    forward_of_axle: float = _f(0.087, "optical centre ahead of the wheel axle [m]", -1.0, 1.0)
    clip_near: float = _f(0.1, "near clip distance [m]", 0.0, 100.0)
    clip_far: float = _f(1.0, "far clip distance [m]", 0.0, 100.0)
    rate: float = _f(14.0, "frames per second; one control step per frame (Gazebo measured 12-14 Hz)",
                     0.1, 10000.0)


@dataclass(frozen=True)
class ActionConfig(_Checked):
    """Wheel speeds of the seven steering actions (the original's motor plugin, rad/s)."""

    speed: float = _f(15.0, "base wheel speed [rad/s] (15 rad/s = 0.6 m/s)", 0.0, 1000.0)
    sharp_divisor: float = _f(7.0, "sharp turn offset = speed / this", 1e-3, 1e6)
    middle_divisor: float = _f(8.5, "turn offset = speed / this", 1e-3, 1e6)
    slight_divisor: float = _f(10.0, "slight turn offset = speed / this", 1e-3, 1e6)


@dataclass(frozen=True)
class QLearningConfig(_Checked):
    """Tabular Q-learning as documented by the original (reinf_matrix_4.py)."""

    episodes: int = _f(2000, "learning episodes", 1, 10**9)
    alpha: float = _f(0.8, "learning rate alpha", 0.0, 1.0)
    gamma: float = _f(0.95, "discount factor gamma", 0.0, 1.0)
    epsilon_min: float = _f(0.01, "epsilon = min + (1 - min) * exp(-decay * episode)", 0.0, 1.0)
    epsilon_decay: float = _f(0.001, "per-episode decay rate of epsilon", 0.0, 100.0)
    # The original had no step limit, so a good driver's episode never ended. About three laps of
    # race_city at 15 rad/s (49 m at 0.6 m/s and 14 frames/s = 1143 steps per lap).
    max_steps: int = _f(3500, "steps after which an episode is truncated", 1, 10**9)
    random_start: bool = _f(False, "start each episode at a random one of the original's poses on the line")

    def epsilon(self, episode: int) -> float:
        return self.epsilon_min + (1.0 - self.epsilon_min) * math.exp(-self.epsilon_decay * episode)


@dataclass(frozen=True)
class SimConfig(_Checked):
    """What the embedded simulator needs besides the track."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    actions: ActionConfig = field(default_factory=ActionConfig)


def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def to_json(cfg: Any) -> str:
    return json.dumps(to_dict(cfg), indent=2, sort_keys=True)


def replace(cfg: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` that names the valid fields when given a wrong one."""
    names = {f.name for f in dataclasses.fields(cfg)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise ValueError(f"unknown {type(cfg).__name__} field(s) {unknown}; valid: {sorted(names)}")
    return dataclasses.replace(cfg, **changes)
