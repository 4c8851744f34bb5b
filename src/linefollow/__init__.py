"""linefollow: a 3pi robot learns to follow a line by reinforcement learning.

Data flows one way: ``track`` and ``robot`` -> ``camera`` -> ``perception`` -> agents, all over
the batched simulator core in ``sim``. See README.md for the map of the package.
"""

__version__ = "0.1.0"
