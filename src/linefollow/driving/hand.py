"""The original's hand-written controller: a ladder on where the line starts in the row."""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass

import numpy as np

from linefollow.config import ConfigError
from linefollow.world import perception


@dataclass(frozen=True)
class HandSpeeds:
    """Wheel speeds in rad/s, biggest to smallest (the original's variable names)."""

    biggest: float = 33.5
    big: float = 30.1
    middle: float = 28.7
    small: float = 27.3
    smallest: float = 26.5   # defined by the original but used in none of its ladder's branches

    @classmethod
    def parse(cls, text: str) -> "HandSpeeds":
        try:
            vals = [float(v) for v in text.split(",")]
        except ValueError:
            raise ConfigError(f"--hand-speeds {text!r}: expected five numbers like 25,22.6,21.6,20.6,20") from None
        if len(vals) != 5 or not all(0 <= v < math.inf for v in vals):   # NaN fails too
            raise ConfigError(f"--hand-speeds {text!r}: expected five finite non-negative numbers "
                             "biggest,big,middle,small,smallest in rad/s")
        return cls(*vals)

    def text(self) -> str:
        """The ``--hand-speeds`` form, which ``parse`` reads back."""
        return ",".join(f"{v:g}" for v in astuple(self))


# ``--hand-speeds``'s default (drive, compare, replay): the fastest recorded set that laps.
DEFAULT_SPEEDS = HandSpeeds().text()


# The recorded Gazebo lap times of each speed set (seed-system.md, section 7).
RECORDED = (
    (HandSpeeds(25, 22.6, 21.6, 20.6, 20), 55.75),
    (HandSpeeds(30, 27.1, 25.9, 24.7, 24), 47.50),
    (HandSpeeds(33, 29.6, 28.2, 26.8, 26), 42.23),
    (HandSpeeds(33.5, 30.1, 28.7, 27.3, 26.5), 41.86),
    (HandSpeeds(34, 30.6, 29.2, 27.8, 27), None),   # left the line
)


class HandController:
    """``left`` = background pixels before the line (row width 50):

    ============== ============================
    left           (linear.x, linear.y)
    ============== ============================
    <= 5           (biggest, small)  sharp left
    (5, 12.5]      (biggest, middle) left
    (12.5, 25]     (biggest, big)    slightly left
    (25, 37.5]     (big, biggest)    slightly right
    (37.5, 45]     (middle, biggest) right
    otherwise      (small, biggest)  sharp right, also with no line
    ============== ============================

    Thresholds scale with the row width (they are 10 %, 25 %, 50 %, 75 %, 90 % of 50 pixels).
    """

    def __init__(self, speeds: HandSpeeds = HandSpeeds()):
        self.speeds = speeds

    def wheels(self, rows: np.ndarray) -> np.ndarray:
        """(N, 2) wheel speeds (right, left) for grey rows (N, W)."""
        mask = perception.segment(rows)
        width = mask.shape[-1]
        left, _ = perception.edges(mask)
        sp = self.speeds
        bounds = width * np.array([5, 12.5, 25, 37.5, 45]) / 50
        table = np.array([
            (sp.biggest, sp.small), (sp.biggest, sp.middle), (sp.biggest, sp.big),
            (sp.big, sp.biggest), (sp.middle, sp.biggest), (sp.small, sp.biggest)])
        return table[np.searchsorted(bounds, left, side="left")]
