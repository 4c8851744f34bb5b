"""Videos of a drive: the robot from above, its camera row and line state beside it.

One video frame per camera frame, at the camera's rate (14 frames/s by default), so the video
runs in real time. ``.mp4`` is H.264 in yuv420p with even frame sizes (what every browser and
player plays), written through imageio-ffmpeg, which ships its own ffmpeg (the ``video`` extra);
``.gif`` is written with Pillow (a core dependency). The frames are re-rendered from the driven
trajectory: the camera row of a pose is what the simulator's camera sees there.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from linefollow.common.errors import LinefollowError
from linefollow.common.extras import install_hint
from linefollow.driving.drive import along_line
from linefollow.engines.core.simulator import Simulator
from linefollow.world.perception import NUM_STATES, STATE_NAMES
from linefollow.world.render import TopDownRenderer
from linefollow.world.track import Pose, Track

FORMATS = (".mp4", ".gif")
PANEL_WIDTH = 260          # pixels of the panel beside the map
ROW_HEIGHT = 48            # the camera row, drawn this tall
INK = (20, 20, 20)
LOST_INK = (200, 30, 30)


def check_target(path: str | Path) -> Path:
    """The video file to write, checked before anything is driven (one clear error line)."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise LinefollowError(f"--video {path}: the file must end in .mp4 or .gif")
    if path.suffix.lower() == ".mp4":
        _ffmpeg()
    if not path.parent.is_dir():
        raise LinefollowError(f"--video {path}: no such folder {path.parent}")
    return path


def _ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError:
        raise LinefollowError("MP4 video needs imageio-ffmpeg: " + install_hint("video")
                              + " (or write a .gif)") from None
    return imageio_ffmpeg


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:          # Pillow < 10.1: one fixed-size bitmap font
        return ImageFont.load_default()


class FrameDrawer:
    """(H, W, 3) uint8 video frames of one robot on ``track``: map on the left, panel on the right."""

    def __init__(self, track: Track, sim: Simulator, title: str = ""):
        self.sim = sim
        self.renderer = TopDownRenderer(track, sim.camera)
        self.title = title
        self.row_index = sim.camera.shape[0] // 2
        self._font, self._big = _font(15), _font(22)
        h, w, _ = self.renderer.shape
        self.shape = (h + h % 2, w + PANEL_WIDTH + (w + PANEL_WIDTH) % 2, 3)

    def draw(self, t: float, pose: Pose, trail: np.ndarray, state: int, laps: int,
             cross_m: float) -> np.ndarray:
        from PIL import Image, ImageDraw

        frame = self.sim.reset(poses=[pose])           # the camera's view from this pose
        row = frame.image[0, self.row_index]
        top = self.renderer.draw(pose.x, pose.y, pose.yaw, trail, row)
        img = np.full(self.shape, 255, np.uint8)
        img[:top.shape[0], :top.shape[1]] = top
        x0 = top.shape[1] + 12
        width = PANEL_WIDTH - 24
        cols = np.arange(width) * len(row) // width
        img[60:60 + ROW_HEIGHT, x0:x0 + width] = row[cols][None, :, None]
        pic = Image.fromarray(img)
        pen = ImageDraw.Draw(pic)
        pen.text((x0, 12), self.title, fill=INK, font=self._font)
        pen.text((x0, 38), "camera row (left = robot's left)", fill=INK, font=self._font)
        pen.rectangle((x0 - 1, 59, x0 + width, 60 + ROW_HEIGHT), outline=INK)
        name = STATE_NAMES[state] if 0 <= state < NUM_STATES else "?"
        pen.text((x0, 122), "line state", fill=INK, font=self._font)
        pen.text((x0, 142), f"{state} {name}", fill=LOST_INK if state == NUM_STATES - 1 else INK,
                 font=self._big)
        pen.text((x0, 190), f"t = {t:6.2f} s   laps {laps}", fill=INK, font=self._font)
        pen.text((x0, 212), f"cross-track {1000 * cross_m:+.0f} mm", fill=INK, font=self._font)
        return np.asarray(pic)


def frames(track: Track, sim: Simulator, trajectory: list, title: str = ""):
    """The video frames of a trajectory of (t, x, y, yaw, state) rows, one per camera frame."""
    drawer = FrameDrawer(track, sim, title)
    cross, laps = along_line(track, trajectory)
    xy = np.array([(x, y) for _, x, y, _, _ in trajectory], dtype=np.float64).reshape(-1, 2)
    start = 0
    for i, (t, x, y, yaw, state) in enumerate(trajectory):
        if i and trajectory[i - 1][4] == NUM_STATES - 1:   # reset after the line was lost
            start = i
        yield drawer.draw(t, Pose(x, y, yaw, "video"), xy[start:i + 1], int(state),
                          int(laps[i]), float(cross[i]))


def write_video(path: str | Path, images, fps: float) -> int:
    """Write ``images`` (an iterable of equal-sized RGB frames) to ``path``; returns the count.

    Written beside the target and renamed at the end: a failure leaves no half video.
    """
    path = Path(path)
    partial = path.with_name(f".partial-{path.stem}{path.suffix}")
    try:
        n = (_write_mp4 if path.suffix.lower() == ".mp4" else _write_gif)(partial, images, fps)
        os.replace(partial, path)
    finally:
        if partial.exists():
            partial.unlink()
    return n


def _write_mp4(path: Path, images, fps: float) -> int:
    ffmpeg = _ffmpeg()
    writer = None
    n = 0
    for img in images:
        if writer is None:
            h, w = img.shape[:2]
            writer = ffmpeg.write_frames(str(path), (w, h), fps=fps, codec="libx264",
                                         pix_fmt_out="yuv420p", macro_block_size=2,
                                         output_params=["-movflags", "+faststart"])
            writer.send(None)
        writer.send(np.ascontiguousarray(img))
        n += 1
    if writer is not None:
        writer.close()
    return n


def _write_gif(path: Path, images, fps: float) -> int:
    from PIL import Image

    pics = [Image.fromarray(img).quantize(colors=64) for img in images]
    if pics:
        pics[0].save(path, save_all=True, append_images=pics[1:], loop=0,
                     duration=int(round(1000 / fps)))
    return len(pics)


def drive_video(path: str | Path, track: Track, sim_cfg, trajectory: list, title: str) -> int:
    """The video of a drive (``driving.drive``'s trajectory) at the camera's frame rate."""
    sim = Simulator(track, 1, sim_cfg, max_steps=None)
    return write_video(path, frames(track, sim, trajectory, title), sim_cfg.camera.rate)
