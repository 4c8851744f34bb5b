"""The limit: the minimum lap time of a point mass on the centreline."""

import json
import math

import numpy as np
import pytest

from linefollow.cli import app as cli
from linefollow.config import PhysicsConfig, SimConfig
from linefollow.driving.limit import (
    camera_lap_limit,
    camera_profile,
    curvature,
    lap_limit,
    look_ahead,
    profile,
)
from linefollow.engines.core.robot import GRAVITY
from linefollow.world.track import Centreline, Pose, Track, render_floor


def _circle(radius: float) -> Track:
    n = int(round(2 * math.pi * radius / 0.01))
    phi = np.arange(n) * (2 * math.pi / n)
    line = Centreline(np.stack([radius * np.cos(phi), radius * np.sin(phi)], axis=1))
    floor = render_floor([(line, 0.069)], line, 1.12, 0.02)
    return Track(f"circle {radius}", line, 0.069, floor, [Pose(radius, 0.0, math.pi / 2)])


@pytest.mark.parametrize("radius", [1.0, 2.5])
@pytest.mark.parametrize("circle", [False, True])
def test_the_limit_of_a_circle_is_the_closed_form(radius, circle):
    phys = PhysicsConfig(friction_circle=circle)
    v = math.sqrt(phys.lateral_friction * GRAVITY * radius)      # below the 2.2 m/s top speed
    assert lap_limit(_circle(radius), SimConfig(physics=phys)) == pytest.approx(
        2 * math.pi * radius / v, rel=1e-4)


def test_the_limit_of_a_circle_at_the_wheel_cap():
    cfg = SimConfig(physics=PhysicsConfig(max_wheel_speed=20.0))
    top = (1 - cfg.physics.wheel_slip) * cfg.robot.wheel_radius * 20.0   # 0.74 m/s < corner speed
    assert lap_limit(_circle(2.5), cfg) == pytest.approx(2 * math.pi * 2.5 / top, rel=1e-4)


def test_curvature_of_an_arc_polyline():
    k, length = curvature(_circle(2.0).line.points)
    assert np.allclose(k, 0.5, rtol=1e-5) and length == pytest.approx(4 * math.pi, rel=1e-5)


def test_race_city_limits_brake_and_cap(race_city):
    """The issue's figures: 40.6 s at 33.5 rad/s ... 30.9 s at 60, 33.7 s with the circle."""
    def lim(cap, circle=False):
        phys = PhysicsConfig(max_wheel_speed=cap, friction_circle=circle)
        return lap_limit(race_city, SimConfig(physics=phys))

    laps = [lim(c) for c in (33.5, 40, 50, 60)]
    assert [round(t, 1) for t in laps] == [40.6, 36.7, 33.2, 30.9]
    assert round(lim(60, True), 1) == 33.7
    prof = profile(race_city)
    assert prof.v.min() == pytest.approx(math.sqrt(0.08 * GRAVITY * 1.67), rel=2e-3)
    assert np.all(prof.v <= prof.v_max + 1e-12)
    # braking: where the profile slows down, no faster than the torque allows
    ds = np.diff(prof.s)
    decel = -(prof.v[1:] ** 2 - prof.v[:-1] ** 2) / (2 * ds)
    assert decel.max() <= 0.925 * 0.04 * 750 * (1 + 1e-6) and decel.max() > 20


def test_limit_cli_text_json_and_plot(tmp_path, capsys):
    assert cli.main(["limit", "--max-wheel-speed", "40"]) == 0
    assert "race_city: 49.06 m, limit 36.7" in capsys.readouterr().out
    out = tmp_path / "lim"
    assert cli.main(["limit", "--friction-circle", "--json", "--out", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["friction_circle"] and round(info["limit_lap_s"], 1) == 33.7
    saved = json.loads((out / "limit.json").read_text())
    assert saved["limit_lap_s"] == info["limit_lap_s"] and len(saved["profile"]["s_m"]) > 900
    assert (out / "limit.png").stat().st_size > 1000
    assert cli.main(["limit", "--max-wheel-speed", "0"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_drive_and_compare_give_every_lap_as_a_ratio_to_the_limit(race_city, capsys):
    from linefollow.driving.drive import HandPolicy, drive
    from linefollow.driving.hand import RECORDED, HandController

    rep = drive(race_city, HandPolicy(HandController(RECORDED[3][0])), laps=2, max_time_s=100)
    assert rep.limit_lap_s == lap_limit(race_city) and len(rep.lap_ratios) == 2
    assert rep.lap_ratios[1] == pytest.approx(rep.lap_times_s[1] / rep.limit_lap_s)
    d = rep.to_dict()
    assert d["lap_ratios_to_limit"] == [round(r, 4) for r in rep.lap_ratios]
    assert f"= {rep.lap_ratios[0]:.3f} x" in rep.summary()
    assert cli.main(["compare", "--drivers", "hand", "--laps", "1", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)["results"][0]["rows"][0]
    ratio = row["mean_lap_s"] / lap_limit(race_city)
    assert row["mean_ratio_to_limit"] == pytest.approx(ratio, abs=1e-3)
    assert rep.camera_limit_lap_s == camera_lap_limit(race_city)
    assert d["lap_ratios_to_camera_limit"] == [round(r, 4) for r in rep.camera_lap_ratios]
    assert row["mean_ratio_to_camera_limit"] == pytest.approx(
        row["mean_lap_s"] / camera_lap_limit(race_city), abs=1e-3)


def _circle_cfg(circle: bool = True) -> SimConfig:
    return SimConfig(physics=PhysicsConfig(friction_circle=circle))


@pytest.mark.parametrize("circle", [False, True])
def test_the_camera_only_limit_of_a_circle_is_its_limit(circle):
    """Every corner is the slowest: being ready for it costs nothing."""
    track = _circle(1.0)
    assert camera_lap_limit(track, _circle_cfg(circle)) == pytest.approx(
        lap_limit(track, _circle_cfg(circle)), rel=1e-9)


def test_the_camera_only_limit_brakes_within_what_the_camera_sees(race_city):
    """With the circle, on a straight: at most sqrt(v_c^2 + 2 mu g L), the slowest corner
    speed v_c reached by braking over the look-ahead L; without it the torque brakes in time."""
    cfg = _circle_cfg()
    mu_g, ahead = cfg.physics.lateral_friction * GRAVITY, look_ahead(cfg)
    assert ahead == pytest.approx(0.329, abs=1e-3)
    cam, lim = camera_profile(race_city, cfg), profile(race_city, cfg)
    v_c = lim.v_max.min()
    assert cam.v.max() == pytest.approx(math.sqrt(v_c ** 2 + 2 * mu_g * ahead), rel=1e-3)
    assert np.all(cam.v <= lim.v + 1e-12) and round(cam.lap_s, 2) == 38.90
    assert camera_lap_limit(race_city, _circle_cfg(False)) == lap_limit(race_city, _circle_cfg(False))


def test_a_camera_that_sees_nothing_ahead_drives_at_the_slowest_corner_speed(race_city):
    cam = camera_profile(race_city, _circle_cfg(), ahead=0.0)
    assert np.allclose(cam.v, cam.v_max.min())
    assert cam.lap_s == pytest.approx(race_city.length / cam.v_max.min(), rel=1e-6)


def test_limit_cli_camera(capsys):
    assert cli.main(["limit", "--camera", "--friction-circle", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["camera_limit_lap_s"] == 38.899 and info["limit_lap_s"] == 33.662
    assert cli.main(["limit", "--camera"]) == 0
    assert "camera-only limit 30.92 s per lap (look-ahead 0.329 m" in capsys.readouterr().out


def test_a_bad_out_is_refused_before_the_work(tmp_path, monkeypatch, capsys):
    from linefollow.cli import app as cli
    from linefollow.driving import limit

    def no_work(*a, **k):
        raise AssertionError("the profile was computed before --out was checked")

    monkeypatch.setattr(limit, "profile", no_work)
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    assert cli.main(["limit", "--out", str(notes)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a folder" in err[0], err
    assert notes.read_text() == "mine"


def test_a_drawn_rings_limit_is_the_rings_not_its_pixel_zigzag(tmp_path):
    """A traced line zigzags by pixels; the limit averages its curvature over
    ``TRACED_CURVATURE_SPAN``: a drawn ring of radius 0.6 m gets about the exact ring's limit
    (each vertex alone read 0.1 m corners: 6.83 s, 1.25 x)."""
    from PIL import Image

    from linefollow.world.track import load_track

    n, radius_px, scale = 200, 60, 0.01
    y, x = np.mgrid[0:n, 0:n]
    ring = np.where(np.abs(np.hypot(x - n / 2, y - n / 2) - radius_px) < 1.5, 0, 255)
    Image.fromarray(ring.astype(np.uint8)).save(tmp_path / "ring.png")
    track = load_track(str(tmp_path / "ring.png"), scale)
    exact = track.length / math.sqrt(0.08 * GRAVITY * radius_px * scale)
    assert profile(track).lap_s == pytest.approx(exact, rel=0.02)


@pytest.mark.parametrize("circle", [False, True])
def test_the_passes_over_floats_give_numpys_doubles(race_city, circle):
    """``_pass`` runs over Python floats for speed; the reference here is the same recurrence
    in numpy's scalars (what it was), compared bit for bit on race_city's tight windows."""
    from linefollow.driving import limit

    cfg = SimConfig(physics=PhysicsConfig(friction_circle=circle))
    lap = limit._lap(race_city, cfg, limit._window(race_city, None))
    ds = lap.seg
    got = limit._pass(lap.v_max, lap.kappa, ds, lap.accel, float(lap.v_max[0]))
    want = np.empty_like(lap.v_max)
    want[0] = lap.v_max[0]
    for i in range(len(want) - 1):
        a = lap.accel(want[i:i + 1], lap.kappa[i:i + 1])[0]     # its arrays' branch
        want[i + 1] = min(lap.v_max[i + 1], np.sqrt(want[i] * want[i] + 2.0 * a * ds[i]))
    assert np.array_equal(got, want)
    assert (got < lap.v_max).any()      # it accelerates somewhere, not only capped
