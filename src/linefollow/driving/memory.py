"""A driver with memory: it maps the lap with its encoders on the first lap, then races it.

What it knows is what a real three_pi could know: its camera row, its wheel encoders, its own
calibration (wheel radius and separation, the slip of its tyres, the grip ``mu g``), and that
the track is a closed loop. It never reads the map pose.

* **Steering**, every lap: pure pursuit of the line's centre in the camera row. The centre's
  pixel is a point on the floor ahead (the camera's geometry, ``Camera.row_x`` and
  ``row_y0``/``row_dy``); the arc through it has curvature ``2 y / (x^2 + y^2)``.
* **The first lap** is driven at ``MemoryConfig.first_speed``, slower than any corner needs,
  while the encoders' distance ``s`` and heading ``theta`` are recorded every frame.
* **Closing the loop**: once the heading has turned a full circle and a little more, the lap
  length ``L`` is the shift that best lays the heading since ``L`` onto the first lap's, up to
  a constant (the least variance of their difference). That constant is the lap's turn as the
  encoders measure it, and a closed loop turns exactly once: its ratio to 2 pi is the
  encoders' scale error (the tyres' rolling radius; MuJoCo's read 7.7 % short), which then
  corrects every distance and heading, the lap's length too.
* **The map** is the curvature along the first lap, ``d theta / d s`` smoothed, and the plan
  the limit's forward-backward speed profile on it (``limit.plan``) with ``grip`` times the
  grip, so that it can always brake to the next corner within the grip the corner leaves.
* **Localising** on later laps: the encoders' distance predicts where along the map the robot
  is; the heading of its last metres laid onto the map's corrects it (the same least squares,
  a few centimetres either way, preferring the prediction where a straight says nothing).
  The speed commanded is the plan's slowest over the next frame's travel and the uncertainty.
* **Within the grip**: the command never asks for a tighter arc than ``mu g`` allows at its
  speed and, with the friction circle, changes by at most what the grip the turn leaves can
  give in one frame (the motors would take the rest from the turn, or lock the wheels).

After a lost line the drive puts the robot back at its start: the map stays and the robot
knows it is at the start of its map again.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from linefollow.config import SimConfig
from linefollow.engines.core.robot import GRAVITY
from linefollow.world import perception
from linefollow.world.camera import Camera


@dataclass(frozen=True)
class MemoryConfig:
    first_speed: float = 0.9      # m/s on the mapping lap: the memoryless driver's safe pace
    grip: float = 0.9             # fraction of mu g the plan may use, turning and braking
    grid: float = 0.02            # m between the map's points
    smooth: float = 0.3           # m: the curvature is the heading's slope over this span
    match: float = 4.0            # m of recent heading laid onto the map to localise
    search: float = 0.3           # m either way of the prediction searched when localising
    closing: float = 1.0          # rad beyond a full circle before the loop is closed
    lost_speed: float = 0.4       # m/s while the line is out of sight


# A localisation's correction is taken when its cost is below SHARP times the search's edges,
# and then GAIN of it (the rest waits for the next frames' evidence).
SHARP = 0.3
GAIN = 0.5
# The loop is closed when the best length's mean squared heading difference is below this
# [rad^2] (the wiggles of a path a frame's pursuit draws are about 0.001).
CLOSED = 0.02
# The encoders' turn over the closed lap may differ from one full turn by at most this
# fraction (their scale error; MuJoCo's tyres: 7.7 %), or it is not the lap.
MAX_SCALE_ERROR = 0.2
# m/s a frame's command may exceed the speed the grip can reach by then (a start from rest
# and the encoders' noise must not hold the robot back)
ACCEL_FLOOR = 0.02


class MemoryPolicy:
    """``driving.Policy`` for one robot: pure pursuit, then the mapped lap's speed plan."""

    name = "memory"

    def __init__(self, sim_cfg: SimConfig | None = None, cfg: MemoryConfig = MemoryConfig()):
        self.sim_cfg = sim_cfg = sim_cfg or SimConfig()
        self.cfg = cfg
        cam = Camera(sim_cfg.camera)
        row = sim_cfg.camera.height // 2
        self._ahead = float(cam.row_x[row])
        self._y0, self._dy = float(cam.row_y0[row]), float(cam.row_dy[row])
        robot, phys = sim_cfg.robot, sim_cfg.physics
        self._ground_r = (1.0 - phys.wheel_slip) * robot.wheel_radius
        self._half = robot.wheel_separation / 2.0
        self._cap = phys.max_wheel_speed
        self._mu_g = phys.lateral_friction * GRAVITY
        self._circle = phys.friction_circle   # one grip for turning and speeding up
        self._dt = 1.0 / sim_cfg.camera.rate
        self.lap_length: float | None = None
        self.odometry_scale = 1.0  # ground distance per encoder distance, from the closed lap
        self._plan = None          # the map's planned speed at each grid point
        self._theta_map = None     # the map's heading at each grid point
        self._map_turn = 0.0       # the map's heading change over one lap (one grid step on)
        self.reset()

    # -- the drive's interface ---------------------------------------------------------------

    def reset(self) -> None:
        """Back at the start: the run's odometry from zero, the map (if any) kept."""
        self._s, self._theta = 0.0, 0.0
        self._trace_s, self._trace_theta = [0.0], [0.0]
        self._phase = 0.0           # where along the map the robot believes it is [m]
        self._last_side = 1.0
        self._last_v = 0.0          # the speed last commanded [m/s]

    def wheels(self, frame) -> np.ndarray:
        self._odometry(frame.wheel_speeds)
        if self._plan is None:
            self._try_closing()
        target = self._target(perception.middle_rows(frame.image)[0])
        if target is None:       # no line: turn towards where it was last seen
            v, kappa = self.cfg.lost_speed, self._last_side * 2.0
        else:
            kappa = target
            v = self.cfg.first_speed if self._plan is None else self._planned_speed()
        return self._wheel_speeds(v, kappa)[None, :]

    # -- seeing ----------------------------------------------------------------------------

    def _target(self, row: np.ndarray) -> float | None:
        """Pure pursuit's curvature towards the line's centre in ``row``; None with no line."""
        mask = perception.segment(row)
        if not mask.any():
            return None
        left, right = perception.edges(mask)
        centre = 0.5 * (left + (len(row) - 1 - right))
        x, y = self._ahead, self._y0 + centre * self._dy
        if y != 0:
            self._last_side = math.copysign(1.0, y)
        return 2.0 * y / (x * x + y * y)

    def _wheel_speeds(self, v: float, kappa: float) -> np.ndarray:
        # the grip left to turn: a tighter arc than mu g allows at v would slide
        v = min(v, math.sqrt(self._mu_g / abs(kappa))) if kappa else v
        # and to speed up: the motors reach a higher command at the torque's rate, which with
        # the friction circle takes the grip the turn needs (a slide out of a bend's exit:
        # 3 of 20 held-out tracks lost the line without this)
        if self._circle:
            now = self._current_speed()
            turning = now * now * abs(kappa)
            grip = self.cfg.grip * self._mu_g
            change = ACCEL_FLOOR + self._dt * math.sqrt(max(grip * grip - turning * turning, 0.0))
            v = min(v, max(self._last_v, now) + change)
            v = max(v, self._last_v - change)
        self._last_v = v
        omega = v * kappa
        right = (v + omega * self._half) / self._ground_r
        left = (v - omega * self._half) / self._ground_r
        return np.clip([right, left], 0.0, self._cap)

    # -- remembering -------------------------------------------------------------------------

    def _odometry(self, encoders) -> None:
        if encoders is None:
            raise ValueError("the memory driver needs the wheel encoders (a dynamic drivetrain)")
        right, left = (float(w) for w in np.asarray(encoders).reshape(-1)[:2])
        v = self._ground_r * (right + left) / 2.0
        omega = self._ground_r * (right - left) / (2.0 * self._half)
        self._s += v * self._dt
        self._theta += omega * self._dt
        self._phase += v * self._dt
        self._trace_s.append(self._s)
        self._trace_theta.append(self._theta)
        if self._plan is not None and self._trace_s[0] < self._s - 3 * self.cfg.match:
            # mapped: localising reads the last ``match`` metres only; a whole drive's trace
            # made every frame's look-up longer (40 laps: 17.7 s, where 10 took 2.5 s)
            cut = bisect.bisect_left(self._trace_s, self._s - 2 * self.cfg.match) - 1
            del self._trace_s[:cut], self._trace_theta[:cut]

    def _heading_on_grid(self, start: float, stop: float) -> np.ndarray:
        grid = np.arange(start, stop, self.cfg.grid)
        return np.interp(grid, self._trace_s, self._trace_theta)

    def _try_closing(self) -> None:
        """Close the loop once the heading has turned a full circle and ``closing`` more: the
        lap length L is the shift that lays the heading since L best onto the first lap's, up
        to one constant (the lap's turn as the encoders measure it; variance of the difference
        over the whole overlap; L > s / 2, since less than two laps have been driven)."""
        if abs(self._theta) < 2 * math.pi + self.cfg.closing:
            return
        g = self.cfg.grid
        theta = self._heading_on_grid(0.0, self._s)
        n = len(theta)
        least = int(round(self.cfg.match / g))      # the shortest overlap compared
        costs = {k: float(np.var(theta[k:] - theta[:n - k]))
                 for k in range(n // 2 + 1, n - least)}
        if not costs:
            return
        k = min(costs, key=costs.get)
        # still falling towards the shortest overlap: the true length may be beyond it, wait
        if k >= n - least - int(round(0.5 / g)) or costs[k] > CLOSED:
            return
        turn = abs(float(np.mean(theta[k:] - theta[:n - k])))
        if abs(turn / (2 * math.pi) - 1.0) > MAX_SCALE_ERROR:
            return                  # not one full turn: not the lap closing
        self._calibrate(2 * math.pi / turn)
        k = int(round(k * 2 * math.pi / turn))
        self.lap_length = k * g
        self._build_map(self._heading_on_grid(0.0, self._s)[:k])
        self._phase = self._s - self.lap_length

    def _calibrate(self, scale: float) -> None:
        """A closed loop turns exactly once: the encoders' turn over the lap gives the ground
        speed's scale (the tyres' rolling radius, which slip and load change); distances and
        headings so far and from now on are scaled by it alike."""
        self.odometry_scale = scale
        self._ground_r *= scale
        self._s *= scale
        self._theta *= scale
        self._phase *= scale
        self._trace_s = [x * scale for x in self._trace_s]
        self._trace_theta = [x * scale for x in self._trace_theta]

    def _build_map(self, theta: np.ndarray) -> None:
        from linefollow.driving.limit import plan

        g = self.cfg.grid
        half = max(1, int(round(self.cfg.smooth / (2 * g))))
        turn = theta[-1] - theta[0] + (theta[1] - theta[0])
        ext = np.concatenate([theta[-half:] - turn, theta, theta[:half] + turn])
        kappa = (ext[2 * half:] - ext[:-2 * half]) / (2 * half * g)
        self._theta_map, self._map_turn = theta, turn
        self._plan = plan(kappa, g, self.sim_cfg, self.cfg.grip)[1]

    def _planned_speed(self) -> float:
        self._localise()
        v = self._plan
        n = len(v)
        ahead = max(self._current_speed(), 0.5) * self._dt * 1.5
        lo = int(math.floor((self._phase - 0.05) / self.cfg.grid))
        hi = int(math.ceil((self._phase + ahead + 0.05) / self.cfg.grid))
        return float(v[np.arange(lo, hi + 1) % n].min())

    def _current_speed(self) -> float:
        if len(self._trace_s) < 2:
            return 0.0
        return (self._trace_s[-1] - self._trace_s[-2]) / self._dt

    def _localise(self) -> None:
        L, g, w = self.lap_length, self.cfg.grid, self.cfg.match
        if self._s < w:
            return
        recent = self._heading_on_grid(self._s - w, self._s)
        n = len(recent)
        shifts = np.arange(-self.cfg.search, self.cfg.search + g / 2, g)
        m, turn = len(self._theta_map), self._map_turn
        # one row of map indices per shift
        idx = np.floor((self._phase + shifts - w) / g).astype(int)[:, None] + np.arange(n)
        ref = self._theta_map[idx % m] + np.floor_divide(idx, m) * turn
        costs = np.var(recent - ref, axis=1)     # any heading offset: its drift
        # correct only where the heading says where it is: a corner in the window makes the
        # costs a valley; on a straight they are flat, and the speed's lag in the corner
        # behind (the heading turns later at speed) would pull the phase back frame by frame
        best = int(np.argmin(costs))
        if costs[best] < SHARP * min(costs[0], costs[-1]):
            self._phase += GAIN * shifts[best]
        self._phase %= L
