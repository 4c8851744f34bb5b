"""The robot's camera: a pinhole looking down at the floor, rendered by ray casting.

On a flat floor a rigidly mounted camera always sees the same floor points in the robot's frame,
so each pixel's ray is intersected with the floor once, at construction; rendering N robots is
then a rotation, a translation and a texture lookup per pixel. A pixel whose ray leaves the clip
range before it reaches the floor sees "nothing" (grey 178, as the Gazebo camera did).

Pixel column 0 is the robot's **left**, as in the original ``/camera/image_raw``.
"""

from __future__ import annotations

import math

import numpy as np

from linefollow.config import CameraConfig
from linefollow.world.track import BEYOND_ROAD, Floor
from linefollow.world.trig import sincos


class Camera:
    def __init__(self, cfg: CameraConfig):
        if cfg.width < 1 or cfg.height < 1:
            raise ValueError("camera width and height must be at least 1 pixel")
        self.cfg = cfg
        f = (cfg.width / 2) / math.tan(cfg.hfov / 2)           # focal length in pixels
        u = (np.arange(cfg.width) + 0.5 - cfg.width / 2) / f     # right of the optical axis
        v = (cfg.height / 2 - np.arange(cfg.height) - 0.5) / f   # above the optical axis
        uu, vv = np.meshgrid(u, v)
        cp, sp = math.cos(cfg.pitch), math.sin(cfg.pitch)
        # Ray in the robot frame (x forward, y left, z up): axis + u * right + v * up.
        rx = cp + vv * sp
        ry = -uu
        rz = -sp + vv * cp
        t = np.where(rz < 0, cfg.height_above_ground / np.maximum(-rz, 1e-12), np.inf)
        rng = t * np.sqrt(rx * rx + ry * ry + rz * rz)  # distance along the ray
        self.hits = (rng >= cfg.clip_near) & (rng <= cfg.clip_far)
        # Without roll, image row r meets the floor on a line parallel to the axle, one distance
        # ahead, at evenly spaced points: pixel p of row r sees (row_x[r], row_y0[r] + p row_dy[r]).
        # Renderers step along the row from these three numbers (the ray of each pixel is not
        # intersected again), so both backends compute the same floats.
        t_row = np.where(self.hits.any(axis=1), t[:, 0], 0.0)
        self.row_x = np.where(t_row > 0, cfg.forward_of_axle + t_row * rx[:, 0], 0.0)
        self.row_y0 = -t_row * u[0]
        self.row_dy = -t_row / f
        self.row_all_hit = self.hits.all(axis=1)
        self.row_any_hit = self.hits.any(axis=1)
        pixel = np.arange(cfg.width, dtype=np.float64)
        self.ground_x = np.where(self.hits, self.row_x[:, None], 0.0).ravel()
        self.ground_y = np.where(self.hits, self.row_y0[:, None] + pixel * self.row_dy[:, None],
                                 0.0).ravel()
        self._pixel = pixel
        self._hits_flat = self.hits.ravel()

    @property
    def shape(self) -> tuple[int, int]:
        return self.cfg.height, self.cfg.width

    def footprint(self) -> dict[str, float]:
        """Where the middle row meets the floor, in the robot frame (metres)."""
        row = self.cfg.height // 2
        gx = self.ground_x.reshape(self.shape)[row]
        gy = self.ground_y.reshape(self.shape)[row]
        per_pixel = float(gy[0] - gy[-1]) / max(self.cfg.width - 1, 1)
        return {"ahead_of_axle": float(gx.mean()), "width": per_pixel * self.cfg.width,
                "metres_per_pixel": per_pixel}

    def look_ahead(self) -> float:
        """How far ahead of the axle the farthest row that meets the floor sees it (metres)."""
        return float(self.row_x[self.row_any_hit].max()) if self.row_any_hit.any() else 0.0

    def render(self, floor: Floor, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
               portable: bool) -> np.ndarray:
        """Grey images (N, height, width) uint8 of robots at poses (N,): each row stepped from
        its first pixel's texel coordinates (``_kernels._texel_index`` computes the same);
        ``portable``: the heading's sine and cosine from trig's own, else libm's."""
        s, c = sincos(yaw, portable)
        c, s = c[:, None, None], s[:, None, None]
        gx, gy0, dy = self.row_x[:, None], self.row_y0[:, None], self.row_dy[:, None]
        col0 = (x[:, None, None] + c * gx - s * gy0 - floor.x_min) / floor.texel
        row0 = (floor.y_max - (y[:, None, None] + s * gx + c * gy0)) / floor.texel
        col = np.floor(col0 + self._pixel * ((-s * dy) / floor.texel))
        row = np.floor(row0 + self._pixel * ((-c * dy) / floor.texel))
        grey = floor.texels(row.reshape(len(x), -1), col.reshape(len(x), -1))
        if not self._hits_flat.all():
            grey = np.where(self._hits_flat, grey, np.uint8(BEYOND_ROAD))
        return grey.reshape(len(x), *self.shape)


def to_rgb(grey: np.ndarray) -> np.ndarray:
    """(…, H, W) grey to (…, H, W, 3) RGB, as the original R8G8B8 camera delivers."""
    return np.repeat(grey[..., None], 3, axis=-1)
