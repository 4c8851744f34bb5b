"""The simulation engines, behind one interface: ``reset``, ``step``, ``step_wheels`` -> ``Frame``.

``core`` is the batched simulator (``engines/core``: N robots as arrays, numba kernels); ``mujoco``
is the original's robot and track in the MuJoCo rigid-body engine (``engines/mujoco``, extra
``mujoco``). Everything that drives a robot takes an ``engine`` name and asks ``simulator`` for it.
"""

from __future__ import annotations

from linefollow.config import ENGINES, STEP_LIMIT, ConfigError, MujocoConfig, SimConfig
from linefollow.world.track import Track


def check_engine(engine: str) -> str:
    if engine not in ENGINES:
        raise ConfigError(f"engine = {engine!r}: choose {', '.join(ENGINES)}")
    return engine


def simulator(track: Track, num_robots: int = 1, cfg: SimConfig | None = None,
              max_steps: int | None = STEP_LIMIT, engine: str = "core",
              backend: str | None = None, mujoco: MujocoConfig | None = None):
    """N robots on ``track`` in the engine named ``engine`` (``backend``: the core's numba or
    numpy; the MuJoCo engine has one; ``mujoco``: its open parameters, default the calibrated)."""
    if check_engine(engine) == "mujoco":
        from linefollow.engines.mujoco.simulator import MujocoSimulator

        return MujocoSimulator(track, num_robots, cfg, max_steps=max_steps, mujoco=mujoco)
    from linefollow.engines.core.simulator import Simulator

    return Simulator(track, num_robots, cfg, max_steps=max_steps, backend=backend)
