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
    if "linefollow/LineFollow-v0" not in registry:
        register(id="linefollow/LineFollow-v0", entry_point="linefollow.env:LineFollowEnv",
                 vector_entry_point="linefollow.env:LineFollowVectorEnv")


_register()
