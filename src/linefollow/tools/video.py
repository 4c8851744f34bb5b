"""Videos of a drive: the robot from above, its camera row and line state beside it.

One video frame per camera frame, at the camera's rate (14 frames/s by default), so the video
runs in real time. ``.mp4`` is H.264 in yuv420p with even frame sizes (what every browser and
player plays), written through imageio-ffmpeg, which ships its own ffmpeg (the ``video`` extra);
``.gif`` is written with Pillow (a core dependency). The frames are re-rendered from the driven
trajectory: the camera row of a pose is what the simulator's camera sees there.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from linefollow.common.atomic import written_beside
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
             cross_m: float, motion: "Motion | None" = None) -> np.ndarray:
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
        if motion is not None:
            for i, line in enumerate(motion.lines()):
                pen.text((x0, 244 + 22 * i), line, fill=INK, font=self._font)
        return np.asarray(pic)


@dataclass
class Motion:
    """What the overlay says of the robot's speed and laps at one frame."""

    speed: float                  # m/s over the last frame (0 after a reset)
    wheels: tuple | None          # (right, left) rad/s, None when the trajectory has none
    lap_s: float                  # time into the current lap
    lap_times: list               # the laps finished so far [s]

    def lines(self) -> list[str]:
        out = [f"speed {self.speed:.2f} m/s"]
        if self.wheels is not None:
            out.append(f"wheels R {self.wheels[0]:5.1f}  L {self.wheels[1]:5.1f} rad/s")
        out.append(f"this lap {self.lap_s:6.2f} s")
        if self.lap_times:
            out.append(f"last lap {self.lap_times[-1]:.2f} s, best {min(self.lap_times):.2f} s")
        return out


def motions(trajectory: list, laps: np.ndarray) -> list[Motion]:
    """Each trajectory row's Motion: speed from the pose change, the wheel speeds the drive
    recorded (rows of 7), and the lap times from where the laps since the last reset went up."""
    rows = np.array([r[:5] for r in trajectory], dtype=np.float64).reshape(-1, 5)
    step = np.hypot(np.diff(rows[:, 1]), np.diff(rows[:, 2]))
    dt = np.maximum(np.diff(rows[:, 0]), 1e-9)
    after_reset = rows[:-1, 4] == NUM_STATES - 1
    speed = np.r_[0.0, np.where(after_reset, 0.0, step / dt)]
    out, lap_times, lap_start = [], [], 0.0
    for i, r in enumerate(trajectory):
        t = float(r[0])
        if i and after_reset[i - 1]:
            lap_start = t                      # timing starts again at the start pose
        elif i and laps[i] > laps[i - 1]:
            lap_times.append(t - lap_start)
            lap_start = t
        wheels = (float(r[5]), float(r[6])) if len(r) >= 7 else None
        out.append(Motion(float(speed[i]), wheels, t - lap_start, list(lap_times)))
    return out


def frames(track: Track, sim: Simulator, trajectory: list, title: str = ""):
    """The video frames of a trajectory of (t, x, y, yaw, state) rows, one per camera frame."""
    drawer = FrameDrawer(track, sim, title)
    cross, laps = along_line(track, trajectory)
    moves = motions(trajectory, laps)
    xy = np.array([r[1:3] for r in trajectory], dtype=np.float64).reshape(-1, 2)
    start = 0
    for i, (t, x, y, yaw, state, *_) in enumerate(trajectory):
        if i and trajectory[i - 1][4] == NUM_STATES - 1:   # reset after the line was lost
            start = i
        yield drawer.draw(t, Pose(x, y, yaw, "video"), xy[start:i + 1], int(state),
                          int(laps[i]), float(cross[i]), moves[i])


def write_video(path: str | Path, images, fps: float) -> int:
    """Write ``images`` (an iterable of equal-sized RGB frames) to ``path``; returns the count.

    Written beside the target and renamed at the end: a failure leaves no half video.
    """
    path = Path(path)
    with written_beside(path) as partial:
        return (_write_mp4 if path.suffix.lower() == ".mp4" else _write_gif)(partial, images, fps)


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


def drive_video(path: str | Path, track: Track, sim_cfg, trajectory: list, title: str,
                progress: bool = True) -> int:
    """The video of a drive (``driving.drive``'s trajectory) at the camera's frame rate, with a
    progress line on stderr (``progress``) while the frames are drawn and encoded."""
    from linefollow.common.progress import Progress

    sim = Simulator(track, 1, sim_cfg, max_steps=None)
    bar = Progress(len(trajectory), f"writing {Path(path).name}") if progress else None

    def counted(images):
        for i, img in enumerate(images):
            yield img
            if bar is not None:
                bar.update(i + 1, "frames")

    try:
        return write_video(path, counted(frames(track, sim, trajectory, title)),
                           sim_cfg.camera.rate)
    finally:
        if bar is not None:
            bar.close()
