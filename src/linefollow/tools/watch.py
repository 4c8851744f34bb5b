"""``drive --render``: the drive shown live in a window, in real time, as it is driven.

The picture is the env's ``"human"`` one (``world.render``: the map from above, the trail, the
camera row above it) in a pygame window (the ``human`` extra), paced at the camera's rate. Where
no window can open (no display, or no pygame) ``unavailable`` says why in one line and the
drive goes on without it. Closing the window stops the drive there.
"""

from __future__ import annotations

import numpy as np

from linefollow.common.extras import install_hint
from linefollow.world.perception import LOST
from linefollow.world.render import TopDownRenderer, close_human, no_display_reason, quiet_sdl


def unavailable() -> str:
    """Why ``drive --render`` cannot open a window here; "" when it can."""
    reason = no_display_reason()
    if reason:
        return reason
    quiet_sdl()
    try:
        import pygame  # noqa: F401
    except ImportError:
        return "pygame is missing: " + install_hint("human")
    return ""


class LiveView:
    """``driving.drive``'s ``on_frame``: draws each frame and shows it at ``fps``."""

    def __init__(self, track, sim_cfg, fps: float):
        self.track, self.sim_cfg, self.fps = track, sim_cfg, fps
        self.renderer = None
        self.window = self.clock = None
        self.trail: list = []

    def __call__(self, t: float, sim, frame) -> bool:
        import pygame

        from linefollow.world.render import show_human

        if self.renderer is None:
            self.renderer = TopDownRenderer(self.track, sim.camera)
        self.trail.append((float(sim.x[0]), float(sim.y[0])))
        row = frame.image[0, frame.image.shape[1] // 2]
        img = self.renderer.draw(float(sim.x[0]), float(sim.y[0]), float(sim.yaw[0]),
                                 np.asarray(self.trail), row)
        if int(frame.state[0]) == LOST:
            self.trail = []                   # the drive resets the robot to its start
        self.window, self.clock = show_human(img, self.window, self.clock, self.fps)
        return not any(e.type == pygame.QUIT for e in pygame.event.get())

    def close(self) -> None:
        if self.window is not None:
            close_human()
