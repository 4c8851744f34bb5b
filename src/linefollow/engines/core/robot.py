"""The three_pi robot: differential-drive kinematics over arrays of N robots.

Commands are the original motor plugin's: ``(linear.x, linear.y)`` of a ``geometry_msgs/Twist``
are the **right** and **left** wheel speeds in rad/s. So ``right > left`` turns left (CCW)::

    v     = r (right + left) / 2        forward speed [m/s]
    omega = r (right - left) / b        turn rate [rad/s], counter-clockwise positive

with wheel radius r = 0.04 m and wheel separation b = 0.168 m.
"""

from __future__ import annotations

import numpy as np

from linefollow.config import RobotConfig
from linefollow.world.trig import sincos


def body_velocity(cfg: RobotConfig, right: np.ndarray, left: np.ndarray):
    """Forward speed [m/s] and turn rate [rad/s] of wheel speeds in rad/s."""
    v = cfg.wheel_radius * (right + left) / 2.0
    omega = cfg.wheel_radius * (right - left) / cfg.wheel_separation
    return v, omega


def integrate(x, y, yaw, v, omega, dt: float, portable: bool):
    """Exact motion at constant (v, omega) for ``dt`` seconds: an arc, or a straight line
    (``portable``: trig's own sines and cosines, else libm's)."""
    turn = omega * dt
    straight = np.abs(turn) < 1e-9
    safe = np.where(straight, 1.0, omega)
    yaw1 = yaw + turn
    s0, c0 = sincos(yaw, portable)
    s1, c1 = sincos(yaw1, portable)
    nx = np.where(straight, x + v * dt * c0, x + v / safe * (s1 - s0))
    ny = np.where(straight, y + v * dt * s0, y - v / safe * (c1 - c0))
    return nx, ny, wrap(yaw1)


def wrap(th):
    """Headings into [-pi, pi): those already there unchanged, the others as (th + pi) % (2 pi)
    - pi (which gives pi for a heading just below -pi). Unchanged, not rounded by the sum with
    pi, so that the sine and cosine the drive computed for a heading are those of the heading
    the camera then looks along (the kernels reuse them: the vector env 1.06-1.10 x)."""
    inside = (th >= -np.pi) & (th < np.pi)
    return np.where(inside, th, (th + np.pi) % (2 * np.pi) - np.pi)


# -- what Gazebo adds: the drivetrain between a command and the motion ----------------------------

GRAVITY = 9.81


class Drivetrain:
    """Per-robot command pipeline and wheel dynamics of ``PhysicsConfig`` (arrays over N robots).

    A camera frame of ``dt`` seconds is integrated in ``K`` sub-steps of ``h = dt / K``:

    1. the command of frame m (times the motor gain, clamped to [-max_wheel_speed,
       max_wheel_speed] as a saturated motor) is queued; it reaches the motor plugin
       ``latency`` seconds after the frame (``D = round(latency / h)`` sub-steps later);
    2. the plugin applies the latest command it has received at its own rate (every ``P``
       sub-steps, ``P = round(1 / (plugin_rate h))``) and holds it in between;
    3. each wheel's speed follows the applied speed with time constant ``motor_time_constant``,
       its change limited to ``torque / (r^2 mass / 2) * h`` per sub-step (the torque limit on a
       wheel accelerating half the robot); with the friction circle, the ground's longitudinal
       acceleration is also limited to ``sqrt((mu g)^2 - a_lat^2)``, a_lat the lateral
       acceleration the new wheel speeds ask for at the old speed (capped at mu g): both wheels
       are shifted by the same amount (the turn is kept), so the tyres brake and accelerate no
       harder than the grip left over by the corner;
    4. the ground moves by ``(1 - wheel_slip)`` of the wheels' surface speed, and the path's
       curvature is limited so that ``|v omega| <= lateral_friction * g``;
    5. the pose moves along the exact arc of each sub-step. Consecutive sub-steps with the same
       (v, omega) are one arc (the motion at constant v, omega for c sub-steps is the arc of
       duration c h), so a robot integrates an arc only when its (v, omega) changes -- at a
       plugin tick that applies a new command, and while the torque limit ramps the wheels --
       and once at the end of the frame. The heading stays unwrapped within the frame (each
       arc's end sine and cosine start the next arc) and is wrapped once at its end.

    The numba kernel (``_kernels._drive_dynamic``) repeats these steps operation for operation.
    """

    def __init__(self, robot_cfg: RobotConfig, phys, dt: float, n: int):
        import math

        self.dynamic = phys.dynamic
        self.dt = dt
        self.r, self.b = robot_cfg.wheel_radius, robot_cfg.wheel_separation
        self.k = max(1, int(round(dt * phys.substep_rate))) if self.dynamic else 1
        self.h = dt / self.k
        delay = int(round(phys.latency / self.h))
        self.d, self.rr = delay // self.k, delay % self.k         # whole frames, then sub-steps
        self.nbuf = self.d + 1
        self.p = max(1, int(round(1.0 / (phys.plugin_rate * self.h)))) if phys.plugin_rate > 0 else 1
        tau = phys.motor_time_constant
        self.alpha = 1.0 - math.exp(-self.h / tau) if tau > 0 else 1.0
        self.max_dw = (phys.motor_torque / (self.r * self.r * phys.mass / 2.0) * self.h
                       if phys.motor_torque > 0 else math.inf)
        self.ground = 1.0 - phys.wheel_slip
        self.lat = phys.lateral_friction * GRAVITY if phys.lateral_friction > 0 else math.inf
        self.gain_r = phys.motor_gain * (1.0 + phys.motor_imbalance)
        self.gain_l = phys.motor_gain * (1.0 - phys.motor_imbalance)
        self.cap = phys.max_wheel_speed
        self.circle = bool(phys.friction_circle and phys.lateral_friction > 0)
        self.portable = phys.trig == "portable"  # trig.sincos's own sines and cosines
        self.buf = np.zeros((n, self.nbuf, 2))   # commands on their way to the plugin
        self.recv = np.zeros((n, 2))             # the latest command the plugin has received
        self.applied = np.zeros((n, 2))          # the command the plugin applies
        self.w = np.zeros((n, 2))                # wheel speeds (right, left) [rad/s]

    def params(self):
        """The kernels' view of these parameters (``_kernels.Drive``, fields named as here)."""
        from linefollow.engines.core._kernels import Drive

        return Drive(dt=self.dt, wheel_radius=self.r, wheel_separation=self.b,
                     dynamic=1 if self.dynamic else 0, k=self.k, h=self.h, d=self.d, rr=self.rr,
                     nbuf=self.nbuf, p=self.p, alpha=self.alpha, max_dw=self.max_dw,
                     ground=self.ground, lat=self.lat, gain_r=self.gain_r, gain_l=self.gain_l,
                     cap=self.cap, circle=1 if self.circle else 0)

    def reset(self, idx, speeds: np.ndarray | None = None) -> None:
        """Robots ``idx`` stand still with a stop command everywhere in the pipeline; with
        ``speeds`` (one per robot, rad/s) they roll straight ahead instead, both wheels at that
        speed, the plugin applying it, as after a long straight. (The pipeline's slots are read
        only once written after the reset.)"""
        w = 0.0 if speeds is None else np.asarray(speeds, dtype=np.float64).reshape(-1, 1)
        self.buf[idx] = 0.0
        self.recv[idx] = w
        self.applied[idx] = w
        self.w[idx] = w

    def step(self, x, y, yaw, odometer, steps, wheels) -> None:
        """One frame for all robots at commands ``wheels`` (N, 2); updates the arrays in place."""
        n = len(x)
        rows = np.arange(n)
        m = steps
        cap = self.cap
        self.buf[rows, m % self.nbuf, 0] = np.minimum(np.maximum(self.gain_r * wheels[:, 0], -cap), cap)
        self.buf[rows, m % self.nbuf, 1] = np.minimum(np.maximum(self.gain_l * wheels[:, 1], -cap), cap)
        w = self.w
        phase = (m * self.k) % self.p          # plugin ticks: sub-steps j with (phase + j) % P == 0
        th = yaw.copy()                        # unwrapped within the frame
        s0, c0 = sincos(th, self.portable)     # sine and cosine of th
        pv = np.zeros(n)                       # the pending arc: (v, omega) for cnt sub-steps
        pw = np.zeros(n)
        cnt = np.zeros(n, dtype=np.int64)
        for j in range(self.k):
            if j == self.rr:
                sel = m >= self.d
                slot = (m - self.d) % self.nbuf
                self.recv[sel] = self.buf[rows[sel], slot[sel]]
            tick = (phase + j) % self.p == 0
            self.applied[tick] = self.recv[tick]
            dw = (self.applied - w) * self.alpha
            old = w.copy() if self.circle else w
            w += np.minimum(np.maximum(dw, -self.max_dw), self.max_dw)
            if self.circle:
                self._grip(old, w)
            v = self.ground * (self.r * (w[:, 0] + w[:, 1]) / 2.0)
            omega = self.ground * (self.r * (w[:, 0] - w[:, 1]) / self.b)
            with np.errstate(divide="ignore", invalid="ignore"):
                omega = np.where(np.abs(v * omega) > self.lat,
                                 np.copysign(self.lat / np.abs(v), omega), omega)
            if j == 0:
                pv, pw = v, omega
            else:
                new = np.flatnonzero((v != pv) | (omega != pw))
                if len(new):
                    self._arc(new, x, y, th, s0, c0, odometer, pv, pw, cnt)
                    pv[new] = v[new]
                    pw[new] = omega[new]
                    cnt[new] = 0
            cnt += 1
        self._arc(rows, x, y, th, s0, c0, odometer, pv, pw, cnt)
        yaw[:] = wrap(th)

    def _grip(self, old, w) -> None:
        """The friction circle: the ground's speed change this sub-step within the grip left."""
        g, r = self.ground, self.r
        v0 = g * (r * (old[:, 0] + old[:, 1]) / 2.0)
        v1 = g * (r * (w[:, 0] + w[:, 1]) / 2.0)
        om1 = g * (r * (w[:, 0] - w[:, 1]) / self.b)
        a_lat = np.minimum(np.abs(v0 * om1), self.lat)
        room = np.sqrt(self.lat * self.lat - a_lat * a_lat) * self.h
        dv = v1 - v0
        over = np.flatnonzero(np.abs(dv) > room)
        if len(over):
            shift = (np.copysign(room[over], dv[over]) - dv[over]) / (g * r)
            w[over, 0] += shift
            w[over, 1] += shift

    def _arc(self, idx, x, y, th, s0, c0, odometer, pv, pw, cnt) -> None:
        """Robots ``idx`` drive their pending arc: (pv, pw) for cnt sub-steps (in place)."""
        v, om, t0, sn0, cs0 = pv[idx], pw[idx], th[idx], s0[idx], c0[idx]
        dur = cnt[idx] * self.h
        turn = om * dur
        straight = np.abs(turn) < 1e-9
        safe = np.where(straight, 1.0, om)
        t1 = t0 + turn
        sn1, cs1 = sincos(t1, self.portable)
        x[idx] = np.where(straight, x[idx] + v * dur * cs0, x[idx] + v / safe * (sn1 - sn0))
        y[idx] = np.where(straight, y[idx] + v * dur * sn0, y[idx] - v / safe * (cs1 - cs0))
        th[idx] = t1
        s0[idx] = sn1
        c0[idx] = cs1
        odometer[idx] += np.abs(v) * dur
