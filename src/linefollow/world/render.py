"""A top-down picture of a robot on its track, in numpy only (no display, no matplotlib).

The picture is the floor texture, block-downsampled (darkest texel wins, so the thin line stays
visible), with the robot's trail (red), the camera row's footprint on the floor (yellow), the
robot as a triangle pointing where it drives (blue), and above the map a strip showing the
camera row itself, each camera pixel widened to fill the picture's width (column 0 = the robot's
left, as the camera delivers it).

``"human"`` rendering shows the same picture in a pygame window; pygame is imported only then.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np

from linefollow.world.camera import Camera
from linefollow.world.track import BEYOND_ROAD, ROAD_GREY, Track

TRAIL = np.array([220, 40, 40], np.uint8)
ROBOT = np.array([40, 90, 230], np.uint8)
FOOTPRINT = np.array([250, 210, 0], np.uint8)
SEPARATOR = np.array([30, 30, 30], np.uint8)


def _palette() -> np.ndarray:
    """Grey texel value -> display colour: line black, road mid grey, beyond the road green-grey."""
    lut = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)
    lut[ROAD_GREY] = (128, 128, 128)
    lut[BEYOND_ROAD] = (196, 214, 190)
    return lut


class TopDownRenderer:
    """Draws (H, W, 3) uint8 pictures of one track; build once, then ``draw`` per frame."""

    def __init__(self, track: Track, camera: Camera, max_size: int = 600, strip_height: int = 24):
        floor = track.floor
        h, w = floor.image.shape
        f = max(1, math.ceil(max(h, w) / max_size))
        hh, ww = -(-h // f) * f, -(-w // f) * f
        padded = np.full((hh, ww), BEYOND_ROAD, np.uint8)
        padded[:h, :w] = floor.image
        small = padded.reshape(hh // f, f, ww // f, f).min(axis=(1, 3))
        # even width and height (with the strip): H.264 in yuv420p, the MP4 every browser plays,
        # needs them, and MoviePy (Gymnasium's RecordVideo) picks yuv420p only then
        extra_rows = (strip_height + 2 + small.shape[0]) % 2
        small = np.pad(small, ((0, extra_rows), (0, small.shape[1] % 2)),
                       constant_values=BEYOND_ROAD)
        self.base = _palette()[small]
        self.scale = floor.texel * f              # metres per picture pixel
        self.x_min, self.y_max = floor.x_min, floor.y_max
        self.strip_height = strip_height
        self.shape = (strip_height + 2 + self.base.shape[0], self.base.shape[1], 3)
        row = camera.shape[0] // 2
        hits = camera.hits[row]
        self._foot = np.stack([camera.ground_x.reshape(camera.shape)[row][hits],
                               camera.ground_y.reshape(camera.shape)[row][hits]], axis=1)
        self._strip_cols = np.arange(self.base.shape[1]) * camera.shape[1] // self.base.shape[1]
        # the 3pi (a 0.2 m disc) as a triangle, nose forward, at least 14 pixels long
        grow = max(1.0, 14 * self.scale / 0.22)
        self._body = grow * np.array([[0.13, 0.0], [-0.09, 0.085], [-0.09, -0.085]])

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) [m] -> fractional (col, row) in the map part of the picture."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.stack([(xy[:, 0] - self.x_min) / self.scale,
                         (self.y_max - xy[:, 1]) / self.scale], axis=1)

    def _plot(self, img: np.ndarray, px: np.ndarray, colour: np.ndarray, radius: int = 0) -> None:
        h, w = img.shape[:2]
        c = np.floor(px[:, 0]).astype(np.int64)
        r = np.floor(px[:, 1]).astype(np.int64)
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                rr, cc = r + dr, c + dc
                ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
                img[rr[ok], cc[ok]] = colour

    def _polyline(self, img: np.ndarray, px: np.ndarray, colour: np.ndarray) -> None:
        if len(px) == 1:
            self._plot(img, px, colour)
            return
        a, b = px[:-1], px[1:]
        n = int(min(max(np.ceil(np.abs(b - a).max()) + 1, 2), 64))
        t = np.linspace(0.0, 1.0, n)[None, :, None]
        self._plot(img, (a[:, None] + t * (b - a)[:, None]).reshape(-1, 2), colour)

    def _triangle(self, img: np.ndarray, tri: np.ndarray, colour: np.ndarray) -> None:
        h, w = img.shape[:2]
        c0, r0 = np.maximum(np.floor(tri.min(axis=0)).astype(int), 0)
        c1, r1 = np.minimum(np.ceil(tri.max(axis=0)).astype(int) + 1, [w, h])
        if c0 >= c1 or r0 >= r1:
            return
        cc, rr = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
        inside_pos = np.ones(cc.shape, bool)
        inside_neg = np.ones(cc.shape, bool)
        for i in range(3):
            (xa, ya), (xb, yb) = tri[i], tri[(i + 1) % 3]
            cross = (xb - xa) * (rr - ya) - (yb - ya) * (cc - xa)
            inside_pos &= cross >= 0
            inside_neg &= cross <= 0
        region = img[r0:r1, c0:c1]
        region[inside_pos | inside_neg] = colour

    def draw(self, x: float, y: float, yaw: float, trail: np.ndarray | None = None,
             camera_row: np.ndarray | None = None) -> np.ndarray:
        """The picture of a robot at (x, y, yaw) with its trail (M, 2) and camera row (W,) grey."""
        img = np.empty(self.shape, np.uint8)
        sh = self.strip_height
        if camera_row is not None:
            grey = np.asarray(camera_row, dtype=np.uint8)[self._strip_cols]
            img[:sh] = grey[None, :, None]
        else:
            img[:sh] = 0
        img[sh:sh + 2] = SEPARATOR
        m = img[sh + 2:]
        m[...] = self.base
        if trail is not None and len(trail):
            self._polyline(m, self.to_pixels(trail), TRAIL)
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s], [s, c]])
        self._plot(m, self.to_pixels(self._foot @ rot.T + (x, y)), FOOTPRINT)
        self._triangle(m, self.to_pixels(self._body @ rot.T + (x, y)), ROBOT)
        return img


# -- "human": a pygame window ----------------------------------------------------------------


def no_display_reason() -> str:
    """Why a window cannot open here ("" when it can): no X11 or Wayland display on Linux."""
    if not sys.platform.startswith("linux"):
        return ""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return ""
    return "no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"


def quiet_sdl() -> None:
    """Before pygame is imported: SDL's dummy drivers where there is no display, and no sound
    ever (nothing here plays any), so that a headless machine prints no XDG_RUNTIME_DIR or
    ALSA errors. Settings the user made are kept."""
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    if no_display_reason():
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


def show_human(img: np.ndarray, window, clock, fps: float):
    """Show ``img`` in a pygame window (opened on first use); returns (window, clock)."""
    quiet_sdl()
    try:
        import pygame
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        from linefollow.common.extras import install_hint

        raise DependencyNotInstalled(
            'render_mode="human" needs pygame: ' + install_hint("human")
            + ' (or use render_mode="rgb_array")'
        ) from exc
    if window is None:
        pygame.display.init()      # the display alone: pygame.init() would open the sound too
        window = pygame.display.set_mode((img.shape[1], img.shape[0]))
        pygame.display.set_caption("linefollow")
        clock = pygame.time.Clock()
    surf = pygame.surfarray.make_surface(np.ascontiguousarray(img.transpose(1, 0, 2)))
    window.blit(surf, (0, 0))
    pygame.event.pump()
    pygame.display.flip()
    clock.tick(fps)
    return window, clock


def close_human() -> None:
    import pygame

    pygame.display.quit()
    pygame.quit()
