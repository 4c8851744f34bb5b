"""linefollow: a 3pi robot learns to follow a line by reinforcement learning.

Data flows one way: ``track`` and ``robot`` -> ``camera`` -> ``perception`` -> agents, all over
the batched simulator core in ``sim``. See README.md for the map of the package.
"""

__version__ = "0.1.0"


def _register() -> None:
    """Register ``linefollow/LineFollow-v0`` with Gymnasium (entry-point strings: nothing heavy
    is imported until an environment is made)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # gymnasium is a dependency, but keep `import linefollow` working
        return
    from .config import STEP_LIMIT

    if "linefollow/LineFollow-v0" not in registry:
        # The step limit is Gymnasium's (max_episode_steps, default config.STEP_LIMIT):
        # gym.make(..., max_episode_steps=M) then ends episodes at M, and make_vec hands M to
        # the vector env. An explicit max_steps=... still limits the env itself.
        register(id="linefollow/LineFollow-v0", entry_point="linefollow.env:LineFollowEnv",
                 vector_entry_point="linefollow.env:LineFollowVectorEnv",
                 max_episode_steps=STEP_LIMIT, kwargs={"max_steps": None})


_register()
