"""The simulator step compiled as one loop over robots (numba, the optional "fast" extra).

``robot_step`` repeats, operation for operation, what the plain numpy path computes in
``robot.py`` (kinematics), ``track.py`` (projection onto the line, floor texture lookup),
``camera.py`` (ray-cast row) and ``perception.py`` (line state), so both give bit-identical
numbers (``tests/test_backends.py`` checks it). numpy alone is the reference; this path exists
because a step's many small numpy operations cost microseconds each, which dominates at N = 1
and at large N (``make bench`` shows both).

Arguments travel in tuples, built once by ``Simulator._kernel_args``:

* ``robots``: x, y, yaw, seg, s_near, progress, cross, odometer, steps (arrays over robots)
* ``camera``: ground_x, ground_y, hits, row_start, width, bounds, line_max, lost, beyond
* ``floor``: image, x_min, y_max, texel
* ``line``: points, seg_dir, seg_len, seg_s, length, window
"""

from __future__ import annotations

import math
import os

import numpy as np

try:
    if os.environ.get("LINEFOLLOW_BACKEND", "").lower() == "numpy":
        raise ImportError("numba disabled by LINEFOLLOW_BACKEND=numpy")
    import numba
except ImportError:  # numba is optional: the numpy path is complete without it
    numba = None

AVAILABLE = numba is not None
PARALLEL_FROM = 256  # robots; below this the serial loop beats thread start-up on 2 cores


def _robot_step(i, right, left, dt, wheel_radius, wheel_separation, robots, line, move):
    """Drive robot i for dt at wheel speeds (right, left), then re-project it onto the line."""
    if not move:
        return
    _drive(i, right, left, dt, wheel_radius, wheel_separation, robots)
    _project(i, robots, line)


def _drive(i, right, left, dt, wheel_radius, wheel_separation, robots):
    """robot.body_velocity + robot.integrate for robot i."""
    x, y, yaw, odometer, steps = robots[0], robots[1], robots[2], robots[7], robots[8]
    v = wheel_radius * (right + left) / 2.0
    omega = wheel_radius * (right - left) / wheel_separation
    turn = omega * dt
    th = yaw[i]
    th1 = th + turn
    if abs(turn) < 1e-9:
        nx = x[i] + v * dt * math.cos(th)
        ny = y[i] + v * dt * math.sin(th)
    else:
        nx = x[i] + v / omega * (math.sin(th1) - math.sin(th))
        ny = y[i] - v / omega * (math.cos(th1) - math.cos(th))
    x[i] = nx
    y[i] = ny
    yaw[i] = (th1 + np.pi) % (2 * np.pi) - np.pi
    odometer[i] += abs(v) * dt
    steps[i] += 1


def _project(i, robots, line):
    """Centreline.project with a hint window, and the progress update of robot i."""
    x, y, seg, s_near, progress, cross = (robots[0], robots[1], robots[3], robots[4], robots[5],
                                          robots[6])
    pts, seg_dir, seg_len, seg_s, length, window = line
    nx = x[i]
    ny = y[i]
    m = pts.shape[0]
    best = np.inf
    best_seg = 0
    best_t = 0.0
    best_rx = 0.0
    best_ry = 0.0
    for k in range(-window, window + 1):
        j = (seg[i] + k) % m
        rx = nx - pts[j, 0]
        ry = ny - pts[j, 1]
        t = rx * seg_dir[j, 0] + ry * seg_dir[j, 1]
        if t < 0.0:
            t = 0.0
        elif t > seg_len[j]:
            t = seg_len[j]
        ex = nx - (pts[j, 0] + t * seg_dir[j, 0])
        ey = ny - (pts[j, 1] + t * seg_dir[j, 1])
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
            best_seg = j
            best_t = t
            best_rx = rx
            best_ry = ry
    s = seg_s[best_seg] + best_t
    c = seg_dir[best_seg, 0] * best_ry - seg_dir[best_seg, 1] * best_rx
    dist = math.sqrt(best)
    cross[i] = dist if c >= 0 else -dist
    ds = s - s_near[i]
    ds -= length * np.round(ds / length)
    progress[i] += ds
    s_near[i] = s
    seg[i] = best_seg


def _look(i, robots, camera, floor, image):
    """Render robot i's camera into image[i] and return its line state."""
    x, y, yaw = robots[0], robots[1], robots[2]
    ground_x, ground_y, hits, row_start, width, bounds, line_max, lost, beyond = camera
    tex, x_min, y_max, texel = floor
    fh, fw = tex.shape
    cy = math.cos(yaw[i])
    sy = math.sin(yaw[i])
    for p in range(ground_x.shape[0]):
        val = beyond
        if hits[p]:
            wx = x[i] + cy * ground_x[p] - sy * ground_y[p]
            wy = y[i] + sy * ground_x[p] + cy * ground_y[p]
            col = math.floor((wx - x_min) / texel)
            row = math.floor((y_max - wy) / texel)
            if col >= 0 and col < fw and row >= 0 and row < fh:
                val = tex[row, col]
        image[i, p] = val
    first = -1
    last = -1
    for p in range(width):
        if image[i, row_start + p] <= line_max:
            if first < 0:
                first = p
            last = p
    if first < 0:
        lft = width
        rgt = width
    else:
        lft = first
        rgt = width - 1 - last
    middle = (lft + (width - rgt)) / 2.0
    st = 0
    while st < bounds.shape[0] and middle > bounds[st]:
        st += 1
    if lft >= width * (99.0 / 100.0) or rgt >= width * (99.0 / 100.0):
        st = lost
    return st


def _step(wheels, dt, wheel_radius, wheel_separation, robots, camera, floor, line, move,
          image, state):
    """One frame for every robot: drive (when ``move``), render, perceive."""
    for i in numba.prange(wheels.shape[0]):
        _robot_step(i, wheels[i, 0], wheels[i, 1], dt, wheel_radius, wheel_separation,
                    robots, line, move)
        state[i] = _look(i, robots, camera, floor, image)


def _qlearning_run(q, alpha, gamma, epsilon, explore_u, random_a, action_wheels, rewards,
                   max_steps, state0, dt, wheel_radius, wheel_separation, robots, camera,
                   floor, line, image):
    """Robot 0 learns until its line is lost, the step limit, or the random draws run out.

    The same algorithm as ``training.train_qlearning`` (its reference): with the draws u, k of
    step t, act k if u < epsilon else argmax Q[s]; drive; update Q[s, a] with the new state's
    reward, bootstrapping unless the line was lost. Returns (steps taken, end, summed reward,
    last state); end is 0 when the draws ran out, 1 when lost, 2 when truncated.
    """
    steps = robots[8]
    s = state0
    ret = 0.0
    lost = camera[7]
    for t in range(explore_u.shape[0]):
        if explore_u[t] < epsilon:
            a = random_a[t]
        else:
            a = 0
            for j in range(1, q.shape[1]):
                if q[s, j] > q[s, a]:
                    a = j
        _robot_step(0, action_wheels[a, 0], action_wheels[a, 1], dt, wheel_radius,
                    wheel_separation, robots, line, True)
        s2 = _look(0, robots, camera, floor, image)
        r = rewards[s2]
        ret += r
        target = r
        if s2 != lost:
            best = q[s2, 0]
            for j in range(1, q.shape[1]):
                if q[s2, j] > best:
                    best = q[s2, j]
            target += gamma * best
        q[s, a] = (1.0 - alpha) * q[s, a] + alpha * target
        s = s2
        if s2 == lost:
            return t + 1, 1, ret, s
        if steps[0] >= max_steps:
            return t + 1, 2, ret, s
    return explore_u.shape[0], 0, ret, s


if AVAILABLE:
    _opts = dict(cache=True, nogil=True)
    _drive = numba.njit(inline="always", **_opts)(_drive)
    _project = numba.njit(inline="always", **_opts)(_project)
    _robot_step = numba.njit(inline="always", **_opts)(_robot_step)
    _look = numba.njit(inline="always", **_opts)(_look)
    # prange is a plain range in the serial build.
    step_serial = numba.njit(**_opts)(_step)
    step_parallel = numba.njit(parallel=True, **_opts)(_step)
    qlearning_run = numba.njit(**_opts)(_qlearning_run)
else:
    step_serial = step_parallel = qlearning_run = None
