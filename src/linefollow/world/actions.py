"""The robot's actions and the reward of each line state (the original's Bot_4.py).

=====  ==============  =======================================
action name            wheel speeds (linear.x = right, linear.y = left)
=====  ==============  =======================================
0      sharp left      (speed + speed/7,   speed - speed/7)
1      left            (speed + speed/8.5, speed - speed/8.5)
2      slightly left   (speed + speed/10,  speed - speed/10)
3      forward         (speed, speed)
4      slightly right  (speed - speed/10,  speed + speed/10)
5      right           (speed - speed/8.5, speed + speed/8.5)
6      sharp right     (speed - speed/7,   speed + speed/7)
7      stop            (0, 0), used when the line is lost; never learned
=====  ==============  =======================================

The reward is that of the new state: 0 in the middle, -1 / -2 / -3 further out on either side and
-1000 when the line is lost.
"""

from __future__ import annotations

import numpy as np

from linefollow.config import ActionConfig

NUM_ACTIONS = 7          # learnable steering actions
STOP = 7
ACTION_NAMES = ("sharp left", "left", "slightly left", "forward", "slightly right", "right",
                "sharp right", "stop")


def wheel_table(cfg: ActionConfig) -> np.ndarray:
    """(8, 2) wheel speeds in rad/s of every action: columns (right = linear.x, left = linear.y)."""
    sp = cfg.speed
    offsets = [sp / cfg.sharp_divisor, sp / cfg.middle_divisor, sp / cfg.slight_divisor, 0.0]
    table = np.zeros((8, 2))
    for a, d in enumerate(offsets):
        table[a] = (sp + d, sp - d)          # turning left: right wheel faster
        table[6 - a] = (sp - d, sp + d)      # its mirror
    table[STOP] = (0.0, 0.0)
    return table
