import math

import numpy as np
import pytest

from linefollow.world.track import (
    BEYOND_ROAD,
    LINE_BLACK,
    ROAD_GREY,
    Centreline,
    TrackError,
    chain_segments,
    load_track,
    race_city_inner,
    random_track,
)

from .conftest import MAP_PNG, need_shared


def test_race_city_is_a_closed_loop_of_the_documented_length(race_city):
    assert race_city.length == pytest.approx(49.0, abs=0.15)
    gap = np.hypot(*(race_city.line.points[0] - race_city.line.points[-1]))
    assert gap < 0.011  # the last 1 cm segment closes the loop
    assert race_city_inner().length == pytest.approx(46.1, abs=0.15)


def test_floor_has_the_three_greys_and_fine_texels(race_city):
    floor = race_city.floor
    assert floor.texel <= 0.005
    assert set(np.unique(floor.image)) == {LINE_BLACK, ROAD_GREY, BEYOND_ROAD}
    # on the line, on the road between the lines, and far outside the road
    p = race_city.start_poses[0]
    assert floor.sample(np.array([p.x]), np.array([-6.2376]))[0] == LINE_BLACK
    assert floor.sample(np.array([p.x]), np.array([-6.0]))[0] == ROAD_GREY
    assert floor.sample(np.array([p.x]), np.array([-7.5]))[0] == BEYOND_ROAD
    assert floor.sample(np.array([100.0]), np.array([100.0]))[0] == BEYOND_ROAD


def test_projection_gives_progress_and_signed_cross_track(race_city):
    line = race_city.line
    s = np.array([1.0, 7.3, 20.0, 40.0])
    xy, yaw = line.point_at(s)
    left = np.stack([-np.sin(yaw), np.cos(yaw)], axis=1)
    for d in (-0.1, 0.0, 0.05):
        ps, pd, _ = line.project(xy + d * left)
        assert np.allclose(ps, s, atol=2e-3)
        assert np.allclose(pd, d, atol=1e-3)


def test_projection_with_a_hint_matches_the_global_search(race_city):
    line = race_city.line
    xy, _ = line.point_at(np.array([3.0, 30.0]))
    s0, d0, seg0 = line.project(xy)
    s1, d1, seg1 = line.project(xy + 0.02, hint=seg0)
    s2, d2, seg2 = line.project(xy + 0.02)
    assert np.array_equal(seg1, seg2) and np.allclose(s1, s2) and np.allclose(d1, d2)


def test_segment_chain_turns_left_for_positive_angles():
    pts, end, th = chain_segments((0.0, 0.0), 0.0, [("S", 1.0), ("A", 1.0, math.pi / 2)])
    assert end == pytest.approx((2.0, 1.0))
    assert th == pytest.approx(math.pi / 2)


def test_random_tracks_are_seeded_smooth_and_closed():
    a, b, c = random_track(3), random_track(3), random_track(4)
    assert np.array_equal(a.line.points, b.line.points)
    assert not np.array_equal(a.line.points[:10], c.line.points[:10])
    assert 10 < a.length < 40
    assert load_track("random:3").length == a.length


def test_a_png_drawing_loads_as_a_track(tmp_path):
    from PIL import Image

    # A ring of radius 2 m drawn at 1 cm per pixel, 6 cm wide.
    n = 500
    yy, xx = np.mgrid[0:n, 0:n]
    r = np.hypot(xx - n / 2, yy - n / 2) * 0.01
    img = np.where(np.abs(r - 2.0) < 0.03, 0, 255).astype(np.uint8)
    path = tmp_path / "ring.png"
    Image.fromarray(img).save(path)
    track = load_track(str(path), scale=0.01)
    assert track.length == pytest.approx(2 * math.pi * 2.0, rel=0.02)
    assert track.line_width == pytest.approx(0.06, abs=0.015)
    assert track.floor.texel <= 0.005
    # driven counter-clockwise: the heading at the start has a positive angular momentum
    p = track.start_poses[0]
    c = np.array([n / 2 * 0.01, n / 2 * 0.01])
    rel = np.array([p.x, p.y]) - c
    assert rel[0] * math.sin(p.yaw) - rel[1] * math.cos(p.yaw) > 0


def test_bad_track_names_and_files_are_clear_errors(tmp_path):
    with pytest.raises(TrackError, match="unknown track"):
        load_track("moon")
    with pytest.raises(TrackError, match="no such file"):
        load_track(str(tmp_path / "none.png"), scale=0.01)
    with pytest.raises(TrackError, match="no such file"):   # before the scale it would need
        load_track(str(tmp_path / "none.png"))
    blank = tmp_path / "blank.png"
    from PIL import Image

    Image.fromarray(np.full((50, 50), 255, np.uint8)).save(blank)
    with pytest.raises(TrackError, match="--scale"):
        load_track(str(blank))
    with pytest.raises(TrackError, match="no dark line"):
        load_track(str(blank), scale=0.01)
    with pytest.raises(TrackError):
        Centreline(np.zeros((2, 2)))


@pytest.mark.shared
def test_our_race_city_lines_lie_on_the_original_texture():
    from linefollow.common.imageio import read_grey
    from linefollow.world.track import race_city, race_city_inner

    grey = read_grey(need_shared(MAP_PNG)).astype(float)
    for track in (race_city(), race_city_inner()):
        pts = track.line.points
        col = np.floor((pts[:, 0] + 6.75654) / 0.01).astype(int)
        row = np.floor((5.43495 - pts[:, 1]) / 0.01).astype(int)
        assert np.mean(grey[row, col] < 50) > 0.995, track.name


def test_a_floor_from_the_cache_is_the_floor_painted_again(tmp_path, monkeypatch):
    from linefollow.world.track import Centreline, render_floor

    monkeypatch.setenv("LINEFOLLOW_CACHE_DIR", str(tmp_path))
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    line = Centreline(np.stack([np.cos(t), np.sin(t)], axis=1))
    painted = render_floor([(line, 0.02)], line, 0.3).image
    (kept,) = (tmp_path / "floors").iterdir()
    assert np.array_equal(render_floor([(line, 0.02)], line, 0.3).image, painted)
    assert not np.array_equal(render_floor([(line, 0.04)], line, 0.3).image, painted)
    kept.write_bytes(b"not a npy")   # a broken entry is painted again, not an error
    assert np.array_equal(render_floor([(line, 0.02)], line, 0.3).image, painted)
    np.save(kept, painted[:-1])      # nor is one of another shape used
    assert np.array_equal(render_floor([(line, 0.02)], line, 0.3).image, painted)
