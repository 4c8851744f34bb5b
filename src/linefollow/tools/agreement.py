"""How far the analytic renderer's images differ from the texture's at the same poses.

The analytic renderer (``CameraConfig.renderer = "analytic"``) draws the floor from the track's
geometry; the texture renderer samples the floor's picture. ``agreement`` drives both side by
side and counts the pixels and line states that differ (``scripts/analytic_vs_texture.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linefollow.config import CameraConfig, SimConfig
from linefollow.engines.core.simulator import Simulator
from linefollow.world.perception import LOST


@dataclass
class Agreement:
    """How far the analytic renderer's frames lie from the texture's (``agreement``)."""

    pixels: int = 0             # pixels compared
    differ: int = 0             # of them, with another grey
    beside: int = 0             # of those, beside an edge of the texture's image
    frames: int = 0             # robot-frames compared
    same_state: int = 0         # of them, with the same line state
    state_gap: int = 0          # the largest state difference where both see the line
    same_poses: bool = True     # whether both simulators held the same poses throughout


def agreement(track, n: int = 64, steps: int = 400, seed: int = 0) -> Agreement:
    """Both renderers at the same poses: n robots at random wheel speeds (10-30 rad/s, the
    same for both; robots that either loses are reset in both), frame by frame compared.
    A pixel is beside an edge when it or a neighbour has another grey in the texture's image."""

    a = Simulator(track, n, SimConfig(camera=CameraConfig(renderer="analytic")))
    t = Simulator(track, n, SimConfig())
    a.reset()
    t.reset()
    rng = np.random.default_rng(seed)
    res = Agreement()
    for _ in range(steps):
        wheels = rng.uniform(10, 30, size=(n, 2))
        fa, ft = a.step_wheels(wheels), t.step_wheels(wheels)
        res.same_poses &= bool(np.array_equal(a.x, t.x) and np.array_equal(a.yaw, t.yaw))
        ia, it = fa.image.reshape(n, -1), ft.image.reshape(n, -1)
        d = ia != it
        change = it[:, 1:] != it[:, :-1]
        edge = np.zeros_like(d)
        edge[:, 1:] |= change
        edge[:, :-1] |= change
        res.pixels += d.size
        res.differ += int(d.sum())
        res.beside += int((d & edge).sum())
        res.frames += n
        res.same_state += int((fa.state == ft.state).sum())
        seen = (fa.state != LOST) & (ft.state != LOST)
        res.state_gap = max(res.state_gap, int(np.abs(fa.state - ft.state)[seen].max(initial=0)))
        lost = fa.lost | ft.lost
        if lost.any():
            a.reset(lost)
            t.reset(lost)
    return res
