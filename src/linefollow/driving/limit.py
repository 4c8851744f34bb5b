"""The limit: a track's minimum lap time for a point mass on its centreline.

A yardstick for any driver: no robot of these physics can lap faster than a point mass that
follows the centreline exactly, with

* the corner speed ``sqrt(mu g / kappa)`` where the centreline curves by ``kappa`` (the lateral
  friction limit, ``lateral_friction``), and never more than the top speed
  ``(1 - wheel_slip) r max_wheel_speed`` (the saturated motors, with the calibrated slip);
* acceleration and braking limited by the wheel torque on the mass (``(1 - slip) r`` times the
  wheel's ``torque / (r^2 mass / 2)``: about 28 m/s^2 at the calibrated defaults) and, with
  ``friction_circle``, also by the grip the corner leaves, ``sqrt((mu g)^2 - (v^2 kappa)^2)``.

The speed profile is the usual forward-backward pass on a closed lap: start at the slowest
point (where the profile must meet its corner speed), accelerate forward as hard as allowed,
then brake backward as hard as allowed; the speed is the smaller of the two. The lap time is
the flying lap (the profile is periodic). A real driver also steers by a camera 0.33 m ahead,
at 14 frames a second: the limit is what no such driver can beat, not what one reaches.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from linefollow.config import SimConfig
from linefollow.engines.core.robot import GRAVITY


@dataclass
class Profile:
    """The limit's speed profile along the lap, from the track's start (s = 0)."""

    s: np.ndarray          # arc length of each point [m]
    kappa: np.ndarray      # curvature of the centreline there [1/m]
    v_max: np.ndarray      # the speed allowed there by the corner and the top speed [m/s]
    v: np.ndarray          # the profile's speed [m/s]
    lap_s: float           # lap time [s]
    top_speed: float       # [m/s]


def curvature(points: np.ndarray, window: int = 0) -> tuple[np.ndarray, float]:
    """Signed curvature at each point of a closed polyline, and its length.

    The turning angle over ``2 window + 1`` vertices divided by the length they span: an exact
    arc gives its curvature, and the jitter of an offset or traced line averages out (a single
    vertex's turn over its own short segments would read a 1 mm kink as a tight corner).
    """
    seg = np.roll(points, -1, axis=0) - points
    length = np.hypot(seg[:, 0], seg[:, 1])
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    turn = (heading - np.roll(heading, 1) + np.pi) % (2 * np.pi) - np.pi
    span = 0.5 * (length + np.roll(length, 1))
    kernel = np.ones(2 * window + 1)
    wrap = lambda v: np.concatenate([v[-window:], v, v[:window]]) if window else v  # noqa: E731
    return (np.convolve(wrap(turn), kernel, "valid") / np.convolve(wrap(span), kernel, "valid"),
            float(length.sum()))


def _limits(sim_cfg: SimConfig) -> tuple[float, float, float]:
    """(top speed [m/s], mu g [m/s^2], torque-limited ground acceleration [m/s^2])."""
    phys, r = sim_cfg.physics, sim_cfg.robot.wheel_radius
    ground = 1.0 - phys.wheel_slip
    top = ground * r * phys.max_wheel_speed
    mu_g = phys.lateral_friction * GRAVITY if phys.lateral_friction > 0 else math.inf
    torque = (ground * r * phys.motor_torque / (r * r * phys.mass / 2.0)
              if phys.motor_torque > 0 else math.inf)
    return top, mu_g, torque


def _pass(v_max: np.ndarray, kappa: np.ndarray, ds: np.ndarray, accel, v0: float) -> np.ndarray:
    """Forward: v[i+1] = min(v_max[i+1], sqrt(v[i]^2 + 2 a(v[i], kappa[i]) ds[i])), v[0] = v0."""
    # Python floats, not numpy's scalars: the same doubles in about a quarter of the time (a
    # drive reports two limits, each two passes: 170 -> 47 ms on race_city with the circle)
    v_max, kappa, ds = v_max.tolist(), kappa.tolist(), ds.tolist()
    v = [float(v0)] * len(v_max)
    for i in range(len(v) - 1):
        a = accel(v[i], kappa[i])
        v[i + 1] = min(v_max[i + 1], math.sqrt(v[i] * v[i] + 2.0 * a * ds[i]))
    return np.array(v)


@dataclass
class _Lap:
    """A track's centreline as the limit sees it, with the physics' acceleration."""

    s: np.ndarray          # arc length of each point [m]
    kappa: np.ndarray      # curvature [1/m]
    seg: np.ndarray        # from each point to the next [m]
    v_max: np.ndarray      # the corner speed, at most the top speed [m/s]
    top: float             # [m/s]
    accel: object          # (speed, curvature) -> the longitudinal acceleration allowed [m/s^2]


def _lap(track, sim_cfg: SimConfig, window: int) -> _Lap:
    points = track.line.points   # its own vertices: an arc's are exact (resampling adds kinks)
    kappa, _ = curvature(points, window)
    return _lap_of(kappa, np.hypot(*(np.roll(points, -1, axis=0) - points).T), sim_cfg)


def _lap_of(kappa: np.ndarray, seg: np.ndarray, sim_cfg: SimConfig, grip: float = 1.0) -> _Lap:
    """The lap of curvature ``kappa`` at points ``seg`` apart, with ``grip`` times mu g."""
    s = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    top, mu_g, torque = _limits(sim_cfg)
    mu_g *= grip
    with np.errstate(divide="ignore"):
        v_max = np.minimum(np.sqrt(mu_g / np.abs(kappa)), top)
    circle = sim_cfg.physics.friction_circle and math.isfinite(mu_g)

    def accel(v, k):
        """Floats (``_pass``) or arrays alike: the same doubles (numpy's square root and
        math's are both correctly rounded)."""
        if not circle:
            return torque + 0.0 * v
        if isinstance(v, float):
            lat = v * v * abs(k)
            return min(torque, math.sqrt(max(mu_g * mu_g - lat * lat, 0.0)))
        lat = v * v * np.abs(k)
        return np.minimum(torque, np.sqrt(np.maximum(mu_g * mu_g - lat * lat, 0.0)))

    return _Lap(s, kappa, seg, v_max, top, accel)


def _fastest(lap: _Lap, v_cap: np.ndarray) -> tuple[np.ndarray, float]:
    """The forward-backward pass under the speed cap ``v_cap``: (speed at each point, lap [s])."""
    n = len(v_cap)
    start = int(np.argmin(v_cap))     # the slowest point: the profile meets its cap there
    order = np.roll(np.arange(n), -start)
    vm, kp = np.append(v_cap[order], v_cap[start]), np.append(lap.kappa[order], lap.kappa[start])
    ds = lap.seg[order]               # ds[i]: from point order[i] to the next
    fwd = _pass(vm, kp, ds, lap.accel, vm[0])
    bwd = _pass(vm[::-1], kp[::-1], ds[::-1], lap.accel, vm[-1])[::-1]
    v_lap = np.minimum(fwd, bwd)
    v = np.empty(n)
    v[order] = v_lap[:-1]
    return v, float(np.sum(2.0 * ds / (v_lap[:-1] + v_lap[1:])))


def _window(track, window: int | None) -> int:
    """Vertices either side for the curvature: ``window``, or by default the track's own
    ``curvature_span`` (0 for exact lines; a drawing's traced line averages over 0.1 m)."""
    if window is not None:
        return window
    span = getattr(track, "curvature_span", 0.0)
    return int(round(span / track.line.spacing)) if span > 0 else 0


def profile(track, sim_cfg: SimConfig | None = None, window: int | None = None) -> Profile:
    """The limit's speed profile on ``track`` with the physics of ``sim_cfg``.

    ``window``: vertices on either side over which the curvature is averaged (0: each vertex's
    own turn, exact on the built-in tracks' arcs; more for a jittery traced drawing). By
    default the track's own (``_window``).
    """
    lap = _lap(track, sim_cfg or SimConfig(), _window(track, window))
    v, lap_s = _fastest(lap, lap.v_max)
    return Profile(lap.s, lap.kappa, lap.v_max, v, lap_s, lap.top)


def look_ahead(sim_cfg: SimConfig) -> float:
    """How far ahead of the axle the camera sees the floor [m] (its farthest row)."""
    from linefollow.world.camera import Camera

    return Camera(sim_cfg.camera).look_ahead()


def _seen_braking(lap: _Lap, ahead: float) -> np.ndarray:
    """At each point, the fastest speed from which the grip left after cornering brakes to the
    track's slowest corner speed within ``ahead`` metres along the line (at the first vertex
    at least that far ahead): all points' backward braking passes side by side."""
    n = len(lap.s)
    length = float(lap.s[-1] + lap.seg[-1])
    j = np.searchsorted(np.concatenate([lap.s, lap.s + length]), lap.s + ahead)
    i = np.arange(n)
    v = np.full(n, float(lap.v_max.min()))
    for back in range(int((j - i).max())):
        k = j - 1 - back                   # the vertex before the one v is the speed at
        active = k >= i
        kk = k % n
        braked = np.sqrt(v * v + 2.0 * lap.accel(v, lap.kappa[kk]) * lap.seg[kk])
        v = np.where(active, np.minimum(lap.v_max[kk], braked), v)
    return v


def camera_profile(track, sim_cfg: SimConfig | None = None, ahead: float | None = None,
                   window: int | None = None) -> Profile:
    """The camera-only limit: ``profile`` with, at every point, the speed also at most one
    that can brake to the track's slowest corner speed within ``ahead`` metres (the camera's
    look-ahead, ``look_ahead``, by default): a point mass that knows only what the camera
    has seen must be ready for the tightest corner just beyond it (docs/fidelity.md)."""
    sim_cfg = sim_cfg or SimConfig()
    lap = _lap(track, sim_cfg, _window(track, window))
    seen = _seen_braking(lap, look_ahead(sim_cfg) if ahead is None else ahead)
    v, lap_s = _fastest(lap, np.minimum(lap.v_max, seen))
    return Profile(lap.s, lap.kappa, lap.v_max, v, lap_s, lap.top)


def plan(kappa: np.ndarray, spacing: float, sim_cfg: SimConfig, grip: float = 1.0):
    """(s, v): the fastest speed profile around a closed lap of curvature ``kappa`` at points
    ``spacing`` apart, turning and braking with at most ``grip`` times mu g (a driver's plan
    on a lap it has mapped: ``driving.memory``)."""
    lap = _lap_of(np.asarray(kappa, dtype=float), np.full(len(kappa), float(spacing)), sim_cfg,
                  grip)
    return lap.s, _fastest(lap, lap.v_max)[0]


def camera_lap_limit(track, sim_cfg: SimConfig | None = None) -> float:
    """The camera-only limit's lap time [s] (``camera_profile``)."""
    return camera_profile(track, sim_cfg).lap_s


def lap_limit(track, sim_cfg: SimConfig | None = None) -> float:
    """The minimum lap time [s] of ``track`` with the physics of ``sim_cfg`` (see the module)."""
    return profile(track, sim_cfg).lap_s


def ratio(lap_s: float, limit_s: float) -> float:
    """A lap time as a multiple of the limit (1.0 = the limit itself)."""
    return round(lap_s / limit_s, 4)


def summary(track, sim_cfg: SimConfig, prof: Profile) -> dict:
    phys = sim_cfg.physics
    return {"track": track.name, "length_m": round(float(track.length), 3),
            "limit_lap_s": round(prof.lap_s, 3), "max_wheel_speed": phys.max_wheel_speed,
            "friction_circle": bool(phys.friction_circle),
            "top_speed_m_per_s": round(prof.top_speed, 4),
            "mean_speed_m_per_s": round(float(track.length) / prof.lap_s, 4),
            "min_speed_m_per_s": round(float(prof.v.min()), 4),
            "physics": dataclasses.asdict(phys)}
