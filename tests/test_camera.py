import numpy as np
import pytest

from linefollow.config import CameraConfig
from linefollow.engines.core.simulator import Simulator
from linefollow.world.camera import Camera, to_rgb
from linefollow.world.track import Pose


def test_row_footprint_matches_the_original_camera():
    fp = Camera(CameraConfig()).footprint()
    assert fp["ahead_of_axle"] == pytest.approx(0.33, abs=0.01)
    assert fp["width"] == pytest.approx(0.335, abs=0.01)


def test_line_is_about_eleven_pixels_wide_when_centred(race_city):
    sim = Simulator(race_city, 1)
    frame = sim.reset(poses=[Pose(-1.0, -6.2376, 0.0)])
    row = frame.image[0, 0]
    assert row.shape == (50,)
    assert 10 <= int((row <= 50).sum()) <= 11
    assert frame.state[0] == 3


def test_column_zero_is_the_robots_left(race_city):
    sim = Simulator(race_city, 2)
    # robot 0 is 8 cm left of the line (line appears on the right), robot 1 8 cm right of it
    frame = sim.reset(poses=[Pose(-1.0, -6.2376 + 0.08, 0.0), Pose(-1.0, -6.2376 - 0.08, 0.0)])
    line0 = np.flatnonzero(frame.image[0, 0] <= 50).mean()
    line1 = np.flatnonzero(frame.image[1, 0] <= 50).mean()
    assert line0 > 25 > line1
    assert frame.state[0] in (4, 5) and frame.state[1] in (1, 2)


def test_multi_row_camera_and_rays_that_miss_the_floor(race_city):
    cam = Camera(CameraConfig(width=64, height=48, clip_far=0.5))
    img = cam.render(race_city.floor, np.array([-1.0]), np.array([-6.2376]), np.array([0.0]),
                     portable=True)
    assert img.shape == (1, 48, 64)
    assert (img[0, 0] == 178).all()          # the top rows look past the clip distance
    assert (img[0, -1] <= 50).any()          # the bottom rows see the line
    assert to_rgb(img).shape == (1, 48, 64, 3)


def test_camera_options_out_of_range_are_rejected():
    from linefollow.config import ConfigError

    with pytest.raises(ConfigError, match="width"):
        CameraConfig(width=0)
    with pytest.raises(ConfigError, match="rate"):
        CameraConfig(rate=-1.0)


def test_the_rows_stepped_floor_points_are_the_rays_intersections():
    """``Camera`` steps along each row from its first pixel: the floor points are those of the
    pinhole's rays (to rounding), and the footprint stays the original's."""
    import math

    cfg = CameraConfig(width=64, height=5)
    cam = Camera(cfg)
    f = (cfg.width / 2) / math.tan(cfg.hfov / 2)
    u = (np.arange(cfg.width) + 0.5 - cfg.width / 2) / f
    v = (cfg.height / 2 - np.arange(cfg.height) - 0.5) / f
    cp, sp = math.cos(cfg.pitch), math.sin(cfg.pitch)
    rz = -sp + v * cp
    t = cfg.height_above_ground / -rz
    gx = cfg.forward_of_axle + t * (cp + v * sp)
    gy = -t[:, None] * u[None, :]
    assert np.allclose(cam.ground_x.reshape(cam.shape), gx[:, None], rtol=0, atol=1e-15)
    assert np.allclose(cam.ground_y.reshape(cam.shape), gy, rtol=0, atol=1e-15)
