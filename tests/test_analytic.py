"""The analytic renderer against the texture it stands in for (``analytic.py``)."""

import numpy as np
import pytest

from linefollow.config import CameraConfig, ConfigError, PhysicsConfig, SimConfig
from linefollow.engines.core import analytic
from linefollow.engines.core.simulator import Simulator
from linefollow.tools.agreement import agreement
from linefollow.world.track import LINE_BLACK, Pose, TrackError, race_city_inner, random_track

ANALYTIC = SimConfig(camera=CameraConfig(renderer="analytic"))


@pytest.mark.parametrize("name", ["race_city", "race_city_inner", "random:3"])
def test_analytic_images_are_the_textures_but_at_edges(name):
    """Measured (docs/benchmarks.md): 0.6-1.2 % of pixels differ, nearly all of them beside an
    edge of the texture's image (a texel boundary falls otherwise), and the line state is the
    same on 98 % of frames, off by one state where it is not."""
    from linefollow.world.track import load_track

    res = agreement(load_track(name), n=48, steps=300)
    assert res.same_poses                         # both renderers saw the same poses
    assert res.state_gap == 1
    assert 0 < res.differ < 0.02 * res.pixels
    assert res.beside > 0.9 * res.differ
    assert res.same_state > 0.97 * res.frames


@pytest.mark.parametrize("physics", [PhysicsConfig(), PhysicsConfig.ideal()])
def test_the_fidelity_laps_stay_within_half_a_percent(physics):
    """The recorded hand-controller laps (``calibrate.hand_sets``): the four sets that lap in
    Gazebo lap within 0.5 % of the texture's times. The fifth, the one that left the line in
    Gazebo and does so with the texture, laps with the analytic renderer (docs/benchmarks.md,
    "The analytic renderer")."""
    from linefollow.tools.calibrate import hand_sets

    cam = SimConfig(camera=CameraConfig(renderer="analytic"), physics=physics)
    a, t = hand_sets(cam), hand_sets(SimConfig(physics=physics))
    for ra, rt in zip(a[:4], t[:4], strict=True):
        assert not ra.lost and not rt.lost
        assert ra.lap_s == pytest.approx(rt.lap_s, rel=0.005)


def test_a_drawing_has_no_geometry_and_says_which_renderer_it_takes(tmp_path):
    from linefollow.common.imageio import write_png
    from linefollow.world.track import track_from_drawing

    yy, xx = np.mgrid[0:200, 0:200]
    ring = np.abs(np.hypot(xx - 100, yy - 100) - 70) < 4
    path = tmp_path / "ring.png"
    write_png(path, np.where(ring, 0, 255).astype(np.uint8))
    track = track_from_drawing(path, 0.02)
    with pytest.raises(TrackError, match="texture"):
        Simulator(track, 1, ANALYTIC)


def test_an_unknown_renderer_is_a_config_error():
    with pytest.raises(ConfigError, match="texture, analytic"):
        CameraConfig(renderer="raytraced")


def test_the_hint_only_shortens_the_walk():
    """A robot whose hint is stale (reset far away, moved by hand between frames) is rendered
    as a fresh simulator renders it at that pose."""
    track = race_city_inner()
    line = track.line
    s = np.linspace(0, line.length, 9, endpoint=False)
    xy, yaw = line.point_at(s)
    poses = [Pose(float(x), float(y), float(h)) for (x, y), h in zip(xy, yaw, strict=True)]
    for backend in ("numpy", "numba"):
        sim = Simulator(track, len(poses), ANALYTIC, backend=backend)
        sim.reset(None, poses)
        sim._row_seg[:] = np.roll(sim._row_seg, 3)      # every hint another robot's
        moved = sim.step_wheels(np.zeros((len(poses), 2)))
        fresh = Simulator(track, len(poses), ANALYTIC, backend=backend).reset(None, poses)
        assert np.array_equal(moved.image, fresh.image)
        assert (fresh.image == LINE_BLACK).any(axis=-1).all()   # every robot sees its line


def test_rows_that_miss_the_floor_see_nothing_in_both_renderers(race_city):
    """A camera tilted up so far that its top rows see past the clip range: those rows are 178
    in both renderers, and the bands are drawn as the texture draws them below."""
    cam = dict(width=40, height=9, pitch=0.25, clip_far=0.6)
    a = Simulator(race_city, 1, SimConfig(camera=CameraConfig(renderer="analytic", **cam)))
    t = Simulator(race_city, 1, SimConfig(camera=CameraConfig(**cam)))
    fa, ft = a.reset(), t.reset()
    missed = ~a.camera.hits.any(axis=1)
    assert missed.any() and not missed.all()
    assert (fa.image[0][missed] == 178).all() and (ft.image[0][missed] == 178).all()
    assert (fa.image[0] != ft.image[0]).mean() < 0.05


def test_geometry_takes_circles_on_arcs_and_straights_elsewhere(race_city):
    """race_city's vertices on its arcs get the arc's circle (radius 1.6725 m for the first
    hairpin), those on its straights none."""
    geom = analytic.Geometry(race_city.bands)
    p = race_city.line.points
    on_bottom_straight = (np.abs(p[:, 1] + 6.2376) < 1e-9) & (p[:, 0] > -4.7) & (p[:, 0] < 1.2)
    assert on_bottom_straight.sum() > 100 and not geom.circle[on_bottom_straight].any()
    r = np.hypot(p[:, 0] - geom.cx, p[:, 1] - geom.cy)
    hairpin = geom.circle & (np.abs(r - 1.6725) < 1e-9)
    assert hairpin.sum() > 400
    assert len(random_track(3).bands.bands) == 2 < analytic.BANDS


def test_the_hint_follows_the_first_row_that_sees_the_floor(race_city):
    """A camera whose top rows see nothing: the hint is the first seeing row's segment, so it
    moves with the robot (3 m along the bottom straight here) in both backends alike."""
    from linefollow.engines.core import _kernels

    cam = CameraConfig(renderer="analytic", width=40, height=9, pitch=0.25, clip_far=0.6)
    sims = [Simulator(race_city, 2, SimConfig(camera=cam), backend=b)
            for b in ["numpy"] + (["numba"] if _kernels.AVAILABLE else [])]
    assert not sims[0].camera.row_any_hit[0]
    for sim in sims:
        sim.reset()
        for _ in range(70):                       # 0.6 m/s for 5 s: 3 m, 300 segments
            sim.step_wheels(np.full((2, 2), 15.0))
        assert (sim.progress > 2.5).all()        # the frames' states do not stop the robots
        gap = np.abs(sim._row_seg - sim._seg)
        assert (np.minimum(gap, len(race_city.line) - gap) <= sim._reach).all()
    if len(sims) == 2:
        assert np.array_equal(sims[0]._row_seg, sims[1]._row_seg)
        assert np.array_equal(sims[0].step_wheels(np.zeros((2, 2))).image,
                              sims[1].step_wheels(np.zeros((2, 2))).image)


def test_along_walks_to_the_segment_a_point_lies_along(race_city):
    """``along`` from far-off starts ends where the point's projection falls within the segment
    (or between two segments outside a bend), and that segment is the nearest or next to it."""
    line = race_city.line
    rng = np.random.default_rng(0)
    s = rng.uniform(0, line.length, 500)
    xy, yaw = line.point_at(s)
    off = rng.uniform(-0.1, 0.1, len(s))
    pts = np.stack([xy[:, 0] - np.sin(yaw) * off, xy[:, 1] + np.cos(yaw) * off], axis=1)
    rel = pts[:, None, :] - line.points[None]                    # every segment, every point
    t_all = np.clip(np.einsum("pjk,jk->pj", rel, line.seg_dir), 0.0, line.seg_len)
    nearest = np.argmin(((rel - t_all[..., None] * line.seg_dir) ** 2).sum(axis=2), axis=1)
    start = nearest + rng.integers(-40, 41, len(s))
    j = analytic.along(line, pts, start)
    t = np.einsum("ij,ij->i", pts - line.points[j], line.seg_dir[j])
    within = (t >= 0) & (t < line.seg_len[j])
    # or in the gap outside a bend: before j and past the previous one's end, or past j's end
    # and before the next one
    prev, nxt = (j - 1) % len(line), (j + 1) % len(line)
    t_prev = np.einsum("ij,ij->i", pts - line.points[prev], line.seg_dir[prev])
    t_next = np.einsum("ij,ij->i", pts - line.points[nxt], line.seg_dir[nxt])
    gap_before = (t < 0) & (t_prev >= line.seg_len[prev])
    gap_after = (t >= line.seg_len[j]) & (t_next < 0)
    assert (within | gap_before | gap_after).all()
    gap = np.abs(j - nearest)
    assert (np.minimum(gap, len(line) - gap) <= 1).all()
    assert within.mean() > 0.9
