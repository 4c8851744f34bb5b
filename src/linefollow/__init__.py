"""linefollow: a 3pi robot learns to follow a line by reinforcement learning.

Data flows one way: the world (``world``: track, camera, perception, modes) -> the engines that
simulate it (``engines``) -> the Gymnasium env (``env``) -> driving and the learners
(``driving``, ``learners``) -> tools, sweeps and the two edges (``cli``, ``ros``).
docs/architecture.md has the map of the package.

The public API, imported on first use (``import linefollow`` stays light)::

    from linefollow import LineFollowEnv, load_track, load_policy, drive
"""

from __future__ import annotations

import sys

__version__ = "0.1.0"

# name -> the module that defines it
_API = {
    "LineFollowEnv": "linefollow.env.gym_env",
    "LineFollowVectorEnv": "linefollow.env.gym_env",
    "Simulator": "linefollow.engines.core.simulator",
    "Frame": "linefollow.engines.frame",
    "SimConfig": "linefollow.config",
    "CameraConfig": "linefollow.config",
    "PhysicsConfig": "linefollow.config",
    "RobotConfig": "linefollow.config",
    "ActionConfig": "linefollow.config",
    "RewardConfig": "linefollow.config",
    "QLearningConfig": "linefollow.config",
    "DQNConfig": "linefollow.config",
    "CEMConfig": "linefollow.config",
    "load_track": "linefollow.world.track",
    "Track": "linefollow.world.track",
    "Pose": "linefollow.world.track",
    "load_policy": "linefollow.policies",
    "drive": "linefollow.driving.drive",
    "DriveReport": "linefollow.driving.drive",
    "HandController": "linefollow.driving.hand",
    "LinefollowError": "linefollow.common.errors",
    "make_vec": "linefollow.learners.sb3",        # extra sb3: an SB3 VecEnv over the vector env
}
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'linefollow' has no attribute {name!r}")
    __import__(_API[name])
    value = getattr(sys.modules[_API[name]], name)
    globals()[name] = value
    return value


def _register() -> None:
    """Register ``linefollow/LineFollow-v0`` with Gymnasium (entry-point strings: nothing heavy
    is imported until an environment is made)."""
    from gymnasium.envs.registration import register, registry

    from linefollow.config import STEP_LIMIT

    if "linefollow/LineFollow-v0" not in registry:
        # The step limit is Gymnasium's (max_episode_steps, default config.STEP_LIMIT):
        # gym.make(..., max_episode_steps=M) then ends episodes at M, and make_vec hands M to
        # the vector env. An explicit max_steps=... still limits the env itself.
        register(id="linefollow/LineFollow-v0", entry_point="linefollow.env.gym_env:LineFollowEnv",
                 vector_entry_point="linefollow.env.gym_env:LineFollowVectorEnv",
                 max_episode_steps=STEP_LIMIT, kwargs={"max_steps": None})


_REGISTRY = "gymnasium.envs.registration"


class _RegisterWhenImported:
    """Registers the env as soon as Gymnasium's registry is imported, not before: importing
    gymnasium takes a quarter of a second, which ``linefollow --help``, ``tracks`` and the
    Q-learning's ``train`` and ``drive`` do not need. (Gymnasium 1.x has no plugin entry
    points; this finder only wraps the loader of that one module.)"""

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name != _REGISTRY:
            return None
        import importlib.util

        sys.meta_path.remove(cls)          # find the real module, once
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            exec_module = spec.loader.exec_module

            def exec_then_register(module):
                exec_module(module)
                _register()   # the registry exists now, while gymnasium's import goes on

            spec.loader.exec_module = exec_then_register
        return spec


if _REGISTRY in sys.modules:
    _register()
else:
    sys.meta_path.insert(0, _RegisterWhenImported)
