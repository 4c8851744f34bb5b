"""Videos: drive --video writes an MP4 (H.264 yuv420p, even size, the camera's rate) or a GIF
with one frame per camera frame; Gymnasium's RecordVideo writes yuv420p MP4s of the env."""

from __future__ import annotations

import gymnasium as gym
import pytest

import linefollow  # noqa: F401
from linefollow.cli.app import main


def _decode(path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    return meta, sum(1 for _ in reader)


def test_drive_video_mp4_decodes_to_one_frame_per_camera_frame(tmp_path, capsys):
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "drive.mp4"
    main(["drive", "--policy", "hand", "--laps", "1", "--max-time", "3", "--video", str(out),
          "--out", str(tmp_path / "run")])
    rows = (tmp_path / "run" / "trajectory.csv").read_text().splitlines()[1:]
    meta, n = _decode(out)
    assert n == len(rows) == 43                     # 3 s at 14 frames/s, and the start frame
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == 14.0
    w, h = meta["size"]
    assert w % 2 == 0 and h % 2 == 0
    assert f"wrote {out}: 43 frames at 14 frames/s" in capsys.readouterr().out
    assert not list(tmp_path.glob(".partial-*"))


def test_drive_video_gif(tmp_path):
    from PIL import Image

    out = tmp_path / "drive.gif"
    main(["drive", "--policy", "hand", "--laps", "1", "--max-time", "1", "--video", str(out)])
    with Image.open(out) as im:
        assert im.n_frames == 15 and im.info["duration"] == 70   # GIF delays are in 1/100 s


def test_drive_video_bad_name_is_one_line(tmp_path, capsys):
    assert main(["drive", "--policy", "hand", "--video", str(tmp_path / "x.avi")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ".mp4 or .gif" in err[0]
    assert main(["drive", "--policy", "hand", "--video", str(tmp_path / "no" / "x.mp4")]) == 2


def test_record_video_writes_yuv420p(tmp_path):
    pytest.importorskip("moviepy")
    pytest.importorskip("imageio_ffmpeg")
    from gymnasium.wrappers import RecordVideo

    env = gym.make("linefollow/LineFollow-v0", render_mode="rgb_array", max_episode_steps=20)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True,
                      disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(3)
        done = terminated or truncated
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    meta, n = _decode(video)
    assert meta["pix_fmt"].startswith("yuv420p") and n >= 2
