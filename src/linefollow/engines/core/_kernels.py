"""The simulator step compiled as one loop over robots (numba, the optional "fast" extra).

``robot_step`` repeats, operation for operation, what the plain numpy path computes in
``robot.py`` (kinematics), ``track.py`` (projection onto the line, floor texture lookup),
``camera.py`` (ray-cast row) and ``perception.py`` (line state), so both give bit-identical
numbers (``tests/test_backends.py`` checks it). numpy alone is the reference; this path exists
because a step's many small numpy operations cost microseconds each, which dominates at N = 1
and at large N (``make bench`` shows both).

Arguments travel in named tuples (numba compiles them; the fields are read by name), built once
by ``Simulator._kernel_args`` and sharing the simulator's arrays:

* ``Robots``: the pose and line-tracking arrays over robots and the drivetrain's state
* ``Drive``: the drivetrain's parameters (``robot.Drivetrain.params``), frame length included
* ``Eye``: the camera's floor points and perception's constants
* ``Floor``: the floor texture and where it lies, or ``Geom``: the floor's geometry (the analytic
  renderer)
* ``Line``: the centreline's segments and the bound of the projection walk
* ``Out``: the arrays a step writes (image, state, reward, lost, truncated, where the robots are)
* ``Start``: the start pose of each robot and its projection onto the line (the vector env's
  autoreset, ``step_auto``)

A scratch row of one int32 per pixel and a row of ``LANE_ROW`` doubles (one of each per thread,
the lanes' drivetrain's: ``_drive_range``) are passed beside them.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import threading
import types
from collections import namedtuple

import numpy as np

from linefollow.world import trig

# numba's threads are GNU OpenMP's where libgomp is installed (its "omp" layer comes before
# "workqueue"), and libgomp's idle threads spin for their next task after every parallel step by
# default: with another busy process on a 2-core host the spinning thread took the core the
# Python between steps needed (N = 4096, two cores: 1/16 to 1/22 of CartPole at load 9-10, 1/3.1
# to 1/3.5 with passive waiting; scripts/cpu_ratios.py --clock wall). libgomp reads this when it
# loads, at the first parallel step; a value the user set stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# numba is optional (the numpy path is complete without it) and imported only when a kernel is
# compiled or loaded from numba's cache (``_jit``): a kernel built ahead of time (aot.py) runs
# without it, and its import costs more than a short command's work.
AVAILABLE = (os.environ.get("LINEFOLLOW_BACKEND", "").lower() != "numpy"
             and importlib.util.find_spec("numba") is not None)
PARALLEL_FROM = 64  # robots per thread at least: ``Simulator`` splits a step over up to THREADS
# numba's own default (its config.NUMBA_NUM_THREADS), worked out without importing it
THREADS = (max(1, int(os.environ.get("NUMBA_NUM_THREADS") or len(os.sched_getaffinity(0))))
           if AVAILABLE else 1)

# The calibrated drivetrain's usual frame, LANES robots at a time (``_drive_range``,
# ``_lanes_frame``): the state of a block of robots as one row of LANES doubles per field in a
# per-thread float64 array, at offsets known when compiling (unsigned: no negative-index
# fix-up), so that the vectoriser sees the rows apart.
LANES = 64
_LANE_FIELDS = "x y th odo s0 c0 w0 w1 a0 a1 r0 r1 t0 good fx fy fth fodo fs fc f0 f1".split()
(_LX, _LY, _LTH, _LODO, _LS0, _LC0, _LW0, _LW1, _LA0, _LA1, _LR0, _LR1, _LT0, _LGOOD, _LFX, _LFY,
 _LFTH, _LFODO, _LFS, _LFC, _LF0, _LF1) = (np.uint64(j * LANES) for j in range(len(_LANE_FIELDS)))
# one row per thread, padded so that two threads' rows never share a cache line
LANE_ROW = (len(_LANE_FIELDS) + 1) * LANES
# Whether the kernels' sines are trig's own, which the lanes compute (``_family`` sets it)
_PORTABLE = True

# The kernels' arguments by name. Drive is a separate argument, not a field of Robots: numba's
# parallel loop cannot take a tuple nested in a tuple.
Robots = namedtuple("Robots", "x y yaw seg s_near progress cross odometer steps "
                              "buf recv applied w seen_yaw seen_sin seen_cos row_seg row_from")
Robots.__doc__ = """Arrays over robots: pose, line tracking (segment hint, arc length of the nearest
point, progress, cross-track), odometer, steps, the drivetrain's state (queued commands,
received command, applied command, wheel speeds; ``robot.Drivetrain``), and the heading the
camera last looked along with its sine and cosine (``_heading``), and the analytic renderer's
hint: the reference segment nearest the first image row and the robot's own segment then
(``_analytic_rows``)."""
Drive = namedtuple("Drive", "dt wheel_radius wheel_separation dynamic k h d rr nbuf p alpha "
                            "max_dw ground lat gain_r gain_l cap circle")
Drive.__doc__ = "The drivetrain's parameters, as ``robot.Drivetrain`` names them."
Eye = namedtuple("Eye", "row_x row_y0 row_dy row_all_hit hits row_start width bounds line_max "
                        "lost beyond row_any_hit pixel")
Eye.__doc__ = """The camera (``Camera.row_x``, ``row_y0``, ``row_dy``: where each image row meets the
floor in the robot frame; rows whose pixels all hit the floor, pixels that hit) and
perception (the middle row's start and width, state bounds, darkest-line grey, LOST, the grey
beyond the floor), the rows with a pixel that hits, and the pixel numbers 0, 1, ... as float64
(``_texel_index``)."""
Floor = namedtuple("Floor", "image flat x_min y_max texel")
Floor.__doc__ = """The floor texture, the same texels as one row-major run (``flat``, a view), and where it
lies (``track.Floor``): what the camera reads."""
Geom = namedtuple("Geom", "points seg_dir seg_len walk reach circle cx cy lo hi value base pixel")
Geom.__doc__ = """The floor's geometry (``analytic.Geometry``), passed where a ``Floor`` would be for the
analytic renderer: the reference polyline, its walk bound and how many segments from the
robot's own a row's may lie (``analytic.reach``), each segment's circle (whether, centre), the
bands' bounds (float32), greys and the base grey (int32), and the pixel numbers 0, 1, ... as
float32. The analytic family of kernels (``kernel(name, True)``) takes it in the ``floor`` argument's
place."""
Line = namedtuple("Line", "points seg_dir seg_len seg_s length max_walk")
Out = namedtuple("Out", "image state reward lost truncated progress cross laps")
Out.__doc__ = """The arrays a step writes: image, line state, reward, lost and truncated flags, and
where each robot is then (progress, cross-track, whole laps: ``Frame``'s copies)."""
Start = namedtuple("Start", "x y yaw s_near cross seg")
Start.__doc__ = """Arrays over robots: the pose each robot restarts at and where it lies on the line
(``Simulator.reset``'s projection), read for the robots ``step_auto`` resets."""


def bind(kernel, *args):
    """The compiled code of ``kernel`` for the types of ``args``, to be called without numba's
    dispatcher (compiled or loaded from the cache now).

    The dispatcher works out the type of every argument at every call; for named tuples of
    arrays that costs about 6 us per call, six times one robot's whole step. The caller must
    pass arguments of the same types (dtype, dimensions, contiguity) at every later call: the
    compiled code does not check them.
    """
    sig = tuple(kernel.typeof_pyval(a) for a in args)
    if sig not in kernel.overloads and not _load_cached(kernel, sig) and not _cached(kernel, sig):
        _note_compiling()
    kernel.compile(sig)     # at once when loaded: the overload is there
    return kernel.overloads[sig].entry_point


def _load_cached(kernel, sig) -> bool:
    """Load ``kernel`` compiled for ``sig`` from numba's cache, as ``Dispatcher.compile`` does but
    without its ``Cache.load_overload``'s first step, the set-up of numba's compiler (it imports
    and installs every typing and lowering registry: 0.12 s of CPU, a tenth of a ``drive``,
    needed to compile a kernel, not to load compiled code). False when not in the cache; then
    numba's own path compiles it (and sets its compiler up). Only kernels without numba's
    runtime (``_nrt=False``): the set-up also starts the runtime, which the threaded kernels
    call (loaded without it, the first threaded step crashed). Private names of numba's: if
    they move, numba's own path loads it too."""
    if kernel.targetoptions.get("_nrt", True):
        return False
    try:
        cres = kernel._cache._load_overload(sig, kernel.targetctx)
        if cres is None:
            return False
        if not cres.objectmode:
            kernel.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
        kernel.add_overload(cres)
        return True
    except Exception:  # noqa: BLE001 (numba's internals changed: its own path is taken)
        return False


# A first run compiles the kernels it needs (seconds each; the default Q-learning's, about
# FIRST_COMPILE_S on a 2-core EPYC), then numba's cache keeps them: say so once, before.
FIRST_COMPILE_S = 30
_noted: list = []


def _cached(kernel, sig) -> bool:
    """Whether numba's cache holds ``kernel`` compiled for ``sig`` (and for this source): what
    ``Dispatcher.compile`` looks up first. Private names of numba's: if they move, no note."""
    try:
        cache = kernel._cache
        key = cache._index_key(sig, kernel.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 (numba's internals changed: only the note is lost)
        return True


def _note_compiling(ahead: bool = False) -> None:
    """The first compilation's one line; numba's JIT says why nothing is built ahead of time
    (engines/core/aot.py) when it is something a user can install."""
    if _noted:
        return
    _noted.append(True)
    if ahead:
        how = "later runs load it from linefollow's cache without numba"
    else:
        from linefollow.engines.core import aot
        why = aot.buildable()
        how = "numba; later runs load it from its cache"
        if why is not None and not why.startswith(aot.AOT_ENV):
            how += f"; {why}, which would let commands start without numba"
    print(f"linefollow: compiling the simulator once, about {FIRST_COMPILE_S} s ({how})",
          file=sys.stderr, flush=True)


def _robot_step(i, right, left, robots, drive, line, move):
    """Drive robot i for a frame at wheel speeds (right, left), then re-project it onto the line."""
    if not move:
        return
    _drive(i, right, left, robots, drive)
    _project(i, robots, line)


def _drive(i, right, left, robots, drive):
    """robot.body_velocity + robot.integrate for robot i, or robot.Drivetrain.step when dynamic."""
    x, y, yaw, odometer, steps = robots.x, robots.y, robots.yaw, robots.odometer, robots.steps
    if drive.dynamic != 0:
        _drive_dynamic(i, right, left, robots, drive)
        steps[i] += 1
        return
    cap = drive.cap                     # the saturated motor, as Simulator._drive
    dt = drive.dt
    right = min(max(right, -cap), cap)
    left = min(max(left, -cap), cap)
    v = drive.wheel_radius * (right + left) / 2.0
    omega = drive.wheel_radius * (right - left) / drive.wheel_separation
    turn = omega * dt
    th = yaw[i]
    th1 = th + turn
    s0, c0 = _sincos(th)
    if abs(turn) < 1e-9:
        nx = x[i] + v * dt * c0
        ny = y[i] + v * dt * s0
    else:
        s1, c1 = _sincos(th1)
        nx = x[i] + v / omega * (s1 - s0)
        ny = y[i] - v / omega * (c1 - c0)
    x[i] = nx
    y[i] = ny
    yaw[i] = _wrap(th1)
    odometer[i] += abs(v) * dt
    steps[i] += 1


def _drive_dynamic(i, right, left, robots, drive):
    """robot.Drivetrain.step for robot i, operation for operation (steps not incremented).

    The pipeline's state lives in locals for the frame. Sub-steps whose wheel speeds, hence
    (v, omega), do not change extend the pending arc; an arc is integrated only when (v, omega)
    changes, and at the end of the frame, as ``Drivetrain.step`` does with its masks.
    """
    x, y, yaw, odometer, steps = robots.x, robots.y, robots.yaw, robots.odometer, robots.steps
    buf, recv, applied, w = robots.buf, robots.recv, robots.applied, robots.w
    k, h, d, rr, nbuf, p, cap = drive.k, drive.h, drive.d, drive.rr, drive.nbuf, drive.p, drive.cap
    m = steps[i]
    mb, ds, tick = _slots(m, nbuf, d, k, p)
    buf[i, mb, 0] = min(max(drive.gain_r * right, -cap), cap)
    buf[i, mb, 1] = min(max(drive.gain_l * left, -cap), cap)
    r0, r1 = recv[i, 0], recv[i, 1]
    a0, a1 = applied[i, 0], applied[i, 1]
    w0, w1 = w[i, 0], w[i, 1]
    xi, yi, th, odo = x[i], y[i], yaw[i], odometer[i]
    s0, c0 = _heading(i, th, robots)
    pv, pw, cnt = 0.0, 0.0, 0           # the pending arc: (pv, pw) for cnt sub-steps
    read = rr if m >= d else k          # the sub-step that receives a queued command
    j = 0
    while j < k:
        if j == read:
            r0 = buf[i, ds, 0]
            r1 = buf[i, ds, 1]
        if j == tick:
            a0 = r0
            a1 = r1
            tick += p
        if a0 == w0 and a1 == w1 and j > 0:
            # Wheels at the applied command: (v, omega) stays until the next read or tick.
            nxt, a0, a1 = _settled_until(j, tick, read, k, r0, r1, a0, a1)
            cnt += nxt - j
            j = nxt
            continue
        w0, w1, v, omega = _wheel_substep(w0, w1, a0, a1, drive, drive.circle != 0)
        if j > 0 and (v != pv or omega != pw):
            xi, yi, th, s0, c0, odo = _arc(xi, yi, th, s0, c0, odo, pv, pw, cnt * h)
            cnt = 0
        pv = v
        pw = omega
        cnt += 1
        j += 1
    xi, yi, th, s0, c0, odo = _arc(xi, yi, th, s0, c0, odo, pv, pw, cnt * h)
    x[i] = xi
    y[i] = yi
    yaw[i] = _wrap(th)
    _known(i, th, s0, c0, robots)
    odometer[i] = odo
    recv[i, 0], recv[i, 1] = r0, r1
    applied[i, 0], applied[i, 1] = a0, a1
    w[i, 0], w[i, 1] = w0, w1


def _settled_until(j, tick, read, k, r0, r1, a0, a1):
    """For wheels at the applied command (a0, a1) at sub-step j: the sub-step where that may
    change (the next read or tick), and the applied command then. To the frame's end when no
    read is due and every tick left re-applies the command received, which the wheels are at:
    the sub-step loop's result in fewer rounds (the vector env 1.02 x)."""
    nxt = min(tick, k)
    if j < read < nxt:
        return read, a0, a1
    if not j < read < k and r0 == a0 and r1 == a1:
        if nxt < k:
            return k, r0, r1     # the ticks' assignments: the same values, the received bits
        return k, a0, a1
    return nxt, a0, a1


def _wheel_substep(w0, w1, a0, a1, drive, circle):
    """One sub-step of the wheels (w0, w1) towards the applied command (a0, a1), torque-limited
    (and within the friction circle where ``circle``: ``drive.circle != 0``), as robot.py: the
    new wheels and the body's (v, omega). The lanes pass a constant False (they drive only
    without the circle): their vectorised loop made the branch a select, and every lane
    computed the circle's square root and divisions (the lanes' drivetrain 1.09 x and 1.11 x
    faster without, AVX-512 and AVX2, ``scripts/lanes_variants_try.py``)."""
    alpha, max_dw, ground, lat = drive.alpha, drive.max_dw, drive.ground, drive.lat
    wheel_radius, wheel_separation = drive.wheel_radius, drive.wheel_separation
    n0 = w0 + min(max((a0 - w0) * alpha, -max_dw), max_dw)
    n1 = w1 + min(max((a1 - w1) * alpha, -max_dw), max_dw)
    if circle:
        n0, n1 = _grip(w0, w1, n0, n1, ground, wheel_radius, wheel_separation, lat, drive.h)
    v = ground * (wheel_radius * (n0 + n1) / 2.0)
    omega = ground * (wheel_radius * (n0 - n1) / wheel_separation)
    if abs(v * omega) > lat:
        omega = math.copysign(lat / abs(v), omega)
    return n0, n1, v, omega


def _drive_range(lo, hi, wheels, robots, drive, lanes):
    """``_drive`` of robots lo..hi-1 at wheel speeds ``wheels[i]``: LANES at a time where
    ``_lanes_ok`` (``_lane_load``, ``_lanes_frame``, ``_lane_stored``), the frames the lanes do
    not take and every frame elsewhere one by one (one inlined drivetrain: a second in every
    kernel that drives doubled their first compilation)."""
    on = _lanes_ok(lo, hi, drive)
    for b in range(lo, hi, np.uint64(LANES)):
        e = min(b + np.uint64(LANES), hi)
        if on:
            for i in range(b, e):
                _lane_load(i, i - b, wheels[i, 0], wheels[i, 1], robots, drive, lanes)
            _lanes_frame(e - b, lanes, drive)
        for i in range(b, e):
            if not (on and _lane_stored(i, i - b, robots, lanes)):
                _drive(i, wheels[i, 0], wheels[i, 1], robots, drive)


def _drive_auto(lo, hi, actions, again, table, start, robots, drive, lanes):
    """``_step_auto``'s drives: robots ``again`` reset at their start, the others driven at
    ``table[actions[i]]``, as ``_drive_range`` drives them."""
    on = _lanes_ok(lo, hi, drive)
    for b in range(lo, hi, np.uint64(LANES)):
        e = min(b + np.uint64(LANES), hi)
        if on:
            for i in range(b, e):
                if not again[i]:   # else its lane is computed from what it held, not stored
                    a = actions[i]
                    _lane_load(i, i - b, table[a, 0], table[a, 1], robots, drive, lanes)
            _lanes_frame(e - b, lanes, drive)
        for i in range(b, e):
            if again[i]:
                _restart(i, start, robots)
            elif not (on and _lane_stored(i, i - b, robots, lanes)):
                a = actions[i]
                _drive(i, table[a, 0], table[a, 1], robots, drive)


def _lanes_ok(lo, hi, drive):
    """Whether robots lo..hi-1 drive LANES at a time: the calibrated drivetrain without the
    friction circle, the kernels' sines trig's own (the lanes' own), and a block's worth of
    robots (below it, one by one costs less than the lanes' loads and stores)."""
    return _PORTABLE and drive.dynamic != 0 and drive.circle == 0 and hi - lo >= LANES


def _lane_load(i, lane, right, left, robots, drive, st):
    """Robot i's command queued as ``_drive_dynamic`` queues it, and its state into lane
    ``lane`` of ``st`` (``_lanes_frame``'s): the first plugin tick t0 of the frame when the
    command it receives arrives at sub-step 0, else k (a frame the lanes do not take)."""
    buf, k, cap = robots.buf, drive.k, drive.cap
    m = robots.steps[i]
    mb, ds, tick = _slots(m, drive.nbuf, drive.d, k, drive.p)
    buf[i, mb, 0] = min(max(drive.gain_r * right, -cap), cap)
    buf[i, mb, 1] = min(max(drive.gain_l * left, -cap), cap)
    read = drive.rr if m >= drive.d else k
    st[_LT0 + lane] = float(tick if read == 0 else k)
    st[_LR0 + lane], st[_LR1 + lane] = buf[i, ds, 0], buf[i, ds, 1]
    st[_LA0 + lane], st[_LA1 + lane] = robots.applied[i, 0], robots.applied[i, 1]
    st[_LW0 + lane], st[_LW1 + lane] = robots.w[i, 0], robots.w[i, 1]
    th = robots.yaw[i]
    st[_LX + lane], st[_LY + lane], st[_LTH + lane] = robots.x[i], robots.y[i], th
    st[_LODO + lane] = robots.odometer[i]
    st[_LS0 + lane], st[_LC0 + lane] = _heading(i, th, robots)


def _lanes_frame(count, st, drive):
    """The frame of lanes 0..count-1 of ``st``, as ``_drive_dynamic`` drives it, for every lane
    whose frame is a usual one (94 % at random actions): its wheels at the applied command when
    the frame begins, the new command received at sub-step 0, the plugin's first tick t0 within
    the frame, and the wheels at the new command within two sub-steps of it (within one when
    t0 is 0), or the command unchanged. Then the loop's arcs are known beforehand
    (``_lane_runs``). Every lane computes them with selects, so that the loop vectorises;
    ``good`` marks the lanes whose frame was a usual one and whose headings stayed within the
    reduced sines' range and in [-pi, pi) (``_wrap`` leaves them); the others' results are not
    used (``_lane_stored``)."""
    k, h = drive.k, drive.h
    for lane in range(count):
        r0, r1, t0 = st[_LR0 + lane], st[_LR1 + lane], st[_LT0 + lane]
        a0, a1, w0, w1 = st[_LA0 + lane], st[_LA1 + lane], st[_LW0 + lane], st[_LW1 + lane]
        x, y, th = st[_LX + lane], st[_LY + lane], st[_LTH + lane]
        odo, s0, c0 = st[_LODO + lane], st[_LS0 + lane], st[_LC0 + lane]
        first = t0 == 0.0   # the tick at sub-step 0: its sub-step is the first
        n0, n1, v0, o0 = _wheel_substep(w0, w1, r0 if first else a0, r1 if first else a1, drive,
                                        False)
        q0, q1, v1, o1 = _wheel_substep(n0, n1, r0, r1, drive, False)
        u0, u1, v2, o2 = _wheel_substep(q0, q1, r0, r1, drive, False)
        same = (r0 == a0) & (r1 == a1)
        at_n, at_q = (n0 == r0) & (n1 == r1), (q0 == r0) & (q1 == r1)
        one = first | same  # the first sub-step's wheels hold for the frame
        two = (not one) & (not at_q)   # two sub-steps from the old wheels to the new command
        usual = (a0 == w0) & (a1 == w1) & (t0 < k) & (at_n if first else (
            same | at_q | ((u0 == r0) & (u1 == r1) & (t0 + 1.0 < k))))
        ca, cb, cc, vc, oc = _lane_runs(one, two, t0, k, v0, o0, v1, o1, v2, o2)
        ok = usual
        for v, om, c in ((v0, o0, ca), (v1, o1, cb), (vc, oc, cc)):
            nx, ny, nth, ns, nc, nodo = _lane_arc(x, y, th, s0, c0, odo, v, om, c * h)
            run = c > 0.0
            ok &= (not run) | (abs(nth) <= trig.LIMIT)
            x, y, th = (nx, ny, nth) if run else (x, y, th)
            s0, c0, odo = (ns, nc, nodo) if run else (s0, c0, odo)
        st[_LGOOD + lane] = 1.0 if ok & (th >= -np.pi) & (th < np.pi) else 0.0
        st[_LFX + lane], st[_LFY + lane], st[_LFTH + lane], st[_LFODO + lane] = x, y, th, odo
        st[_LFS + lane], st[_LFC + lane] = s0, c0
        st[_LF0 + lane] = n0 if one else (q0 if at_q else u0)
        st[_LF1 + lane] = n1 if one else (q1 if at_q else u1)


def _lane_runs(one, two, t0, k, v0, o0, v1, o1, v2, o2):
    """A usual frame's sub-steps as the loop's arcs: runs A (the old wheels, (v0, o0), for t0
    sub-steps), B (the first sub-step towards the new command, (v1, o1), when a second
    follows) and C (the rest: (v0, o0) when ``one``, else the new wheels'), as (A's, B's and
    C's sub-step counts, C's (v, omega)). Neighbouring runs with the same (v, omega) are one
    arc at the later run's, the loop's pending arc; a count of 0 is no arc."""
    ca = 0.0 if one else t0
    cb = 1.0 if two else 0.0
    cc = k - ca - cb
    vc, oc = (v0, o0) if one else ((v2, o2) if two else (v1, o1))
    b_into_c = two & (v2 == v1) & (o2 == o1)
    cc, cb = (cc + cb, 0.0) if b_into_c else (cc, cb)
    a_on = (not one) & (v1 == v0) & (o1 == o0)   # the sub-step after A is B's, or C's first
    cb, cc = ((cb + ca, cc) if cb > 0.0 else (cb, cc + ca)) if a_on else (cb, cc)
    ca = 0.0 if a_on else ca
    return ca, cb, cc, vc, oc


def _lane_arc(x, y, th, s0, c0, odo, v, omega, dur):
    """``_arc`` with selects for its branches and ``_sincos_reduced`` for its sine: the same
    numbers where the new heading lies within ``trig.LIMIT`` (``_lanes_frame`` checks)."""
    turn = omega * dur
    th1 = th + turn
    s1, c1 = _sincos_reduced(th1)
    straight = abs(turn) < 1e-9
    keep = straight & (th1 == th)
    s1 = s0 if keep else s1
    c1 = c0 if keep else c1
    q = v / omega   # inf or NaN when straight, and not used then
    nx = x + v * dur * c0 if straight else x + q * (s1 - s0)
    ny = y + v * dur * s0 if straight else y - q * (c1 - c0)
    return nx, ny, th1, s1, c1, odo + abs(v) * dur


def _lane_stored(i, lane, robots, st):
    """Whether lane ``lane`` of ``st`` holds robot i's frame (a usual one); if so, its end
    written as ``_drive_dynamic`` ends it, steps counted as ``_drive`` counts them."""
    if st[_LGOOD + lane] == 0.0:
        return False
    th = st[_LFTH + lane]
    robots.x[i], robots.y[i], robots.yaw[i] = st[_LFX + lane], st[_LFY + lane], th
    _known(i, th, st[_LFS + lane], st[_LFC + lane], robots)
    robots.odometer[i] = st[_LFODO + lane]
    robots.recv[i, 0], robots.recv[i, 1] = st[_LR0 + lane], st[_LR1 + lane]
    robots.applied[i, 0], robots.applied[i, 1] = st[_LR0 + lane], st[_LR1 + lane]
    robots.w[i, 0], robots.w[i, 1] = st[_LF0 + lane], st[_LF1 + lane]
    robots.steps[i] += 1
    return True


def _look_along(i, robots):
    """(sin, cos) of robot i's heading for its camera: those kept for it (by its drive, which
    ended with this heading, or by the last look), else anew and kept (``_known``), where the
    next frame's drive starts from them (``_heading``)."""
    yaw = robots.yaw[i]
    if robots.seen_yaw[i] == yaw:
        return robots.seen_sin[i], robots.seen_cos[i]
    sy, cy = _sincos(yaw)
    _known(i, yaw, sy, cy, robots)
    return sy, cy


def _heading(i, th, robots):
    """(sin th, cos th) of robot i, from what was kept for the same heading (``_known``, the
    camera's ``_look_along``), else anew: the same numbers either way. Any change of the heading
    in between (a reset, a new pose) fails the exact comparison; a NaN never compares equal."""
    if robots.seen_yaw[i] == th:
        return robots.seen_sin[i], robots.seen_cos[i]
    return _sincos(th)


def _known(i, th, s, c, robots):
    """Keep (s, c) = (sin th, cos th) for robot i when its heading is th. The drive computed
    them for the heading th it ended with: ``_wrap`` leaves a heading in [-pi, pi) unchanged,
    so the camera looks along th and need not compute them again (the vector env 1.06-1.10 x).
    Only the calibrated drive keeps them: the kinematic one is compiled into every kernel too
    (one branch), and keeping its pair made the first compilation 26 -> 30.5 s."""
    if robots.yaw[i] == th:
        robots.seen_yaw[i] = th
        robots.seen_sin[i] = s
        robots.seen_cos[i] = c


def _sincos_libm(x):
    """(sin x, cos x) from the platform's maths library (``PhysicsConfig.trig = "libm"``; the
    kernels' ``_sincos``, see ``kernel``)."""
    return math.sin(x), math.cos(x)


def _sincos_portable(x):
    """``trig.sincos``'s own (sin x, cos x), the same operations as its numpy code, so that
    both backends give the same bits; branch-free but for the hand-over to libm."""
    if not abs(x) <= trig.LIMIT:
        return math.sin(x), math.cos(x)
    return _sincos_reduced(x)


def _sincos_reduced(x):
    """``_sincos_portable`` of an x within ``trig.LIMIT``: no branch, no call (a loop of them
    vectorises; ``scripts/drive_lockstep_try.py``)."""
    k = np.floor(x * trig.TWO_OVER_PI + 0.5)
    r = (x - k * trig.PIO2_HI) - k * trig.PIO2_LO
    z = r * r
    s = r + r * z * (trig.S1 + z * (trig.S2 + z * (trig.S3 + z * (trig.S4 + z * (
        trig.S5 + z * trig.S6)))))
    c = (1.0 - 0.5 * z) + z * z * (trig.C1 + z * (trig.C2 + z * (trig.C3 + z * (trig.C4 + z * (
        trig.C5 + z * trig.C6)))))
    n = int(k) & 3
    odd = (n & 1) == 1
    so = c if odd else s
    co = s if odd else c
    so = -so if n >= 2 else so
    co = -co if (n == 1) | (n == 2) else co
    return so, co


def _slots(m, nbuf, d, k, p):
    """Frame m's queue slots and first plugin tick: (m % nbuf where its command is queued,
    (m - d) % nbuf where the command it receives waits, the first sub-step j with
    (m k + j) % p == 0). Integer division is the slowest operation of the drivetrain: one
    m % nbuf, and the read slot from it (robot.Drivetrain's queue has nbuf = d + 1 slots, so
    (m - d) % nbuf is (m % nbuf + 1) % nbuf)."""
    mb = m % nbuf if nbuf > 1 else 0
    if nbuf == d + 1:
        ds = mb + 1 if mb + 1 < nbuf else 0
    else:
        ds = (m - d) % nbuf
    tick = p - (m * k) % p
    if tick == p:
        tick = 0
    return mb, ds, tick


def _wrap(th):
    """robot.wrap of one heading, bit for bit: unchanged in [-pi, pi) (the usual case: a frame
    turns little), else (th + pi) % (2 pi) - pi (a float % is a library call)."""
    if th >= -np.pi and th < np.pi:
        return th
    return (th + np.pi) % (2 * np.pi) - np.pi


def _grip(o0, o1, w0, w1, ground, wheel_radius, wheel_separation, lat, h):
    """Drivetrain._grip of one robot: wheels (o0, o1) -> (w0, w1) within the friction circle."""
    v0 = ground * (wheel_radius * (o0 + o1) / 2.0)
    v1 = ground * (wheel_radius * (w0 + w1) / 2.0)
    om1 = ground * (wheel_radius * (w0 - w1) / wheel_separation)
    a_lat = min(abs(v0 * om1), lat)
    room = math.sqrt(lat * lat - a_lat * a_lat) * h
    dv = v1 - v0
    if abs(dv) > room:
        shift = (math.copysign(room, dv) - dv) / (ground * wheel_radius)
        w0 += shift
        w1 += shift
    return w0, w1


def _arc(x, y, th, s0, c0, odo, v, omega, dur):
    """Drivetrain._arc of one robot: (v, omega) for dur seconds from heading th (sine s0, cosine c0)."""
    turn = omega * dur
    th1 = th + turn
    if abs(turn) < 1e-9:
        # A heading that does not change keeps its sine and cosine: the same numbers without
        # the call (a straight or standing robot; the drivetrain 101 -> 91 ns at random actions).
        s1, c1 = (s0, c0) if th1 == th else _sincos(th1)
        nx = x + v * dur * c0
        ny = y + v * dur * s0
    else:
        s1, c1 = _sincos(th1)
        nx = x + v / omega * (s1 - s0)
        ny = y - v / omega * (c1 - c0)
    return nx, ny, th1, s1, c1, odo + abs(v) * dur


def _seg_d2(j, nx, ny, pts, seg_dir, seg_len):
    """Squared distance from (nx, ny) to segment j, and the clamped position t along it."""
    rx = nx - pts[j, 0]
    ry = ny - pts[j, 1]
    # min/max, not if/elif: numba's branches made this 10x slower (35 ns instead of 3 ns).
    t = min(max(rx * seg_dir[j, 0] + ry * seg_dir[j, 1], 0.0), seg_len[j])
    ex = nx - (pts[j, 0] + t * seg_dir[j, 0])
    ey = ny - (pts[j, 1] + t * seg_dir[j, 1])
    return ex * ex + ey * ey, t


def _project(i, robots, line):
    """Centreline.project's walk from the hint segment, and the progress update of robot i."""
    seg, s_near, progress, cross = robots.seg, robots.s_near, robots.progress, robots.cross
    pts, seg_dir, seg_s = line.points, line.seg_dir, line.seg_s
    length = line.length
    nx = robots.x[i]
    ny = robots.y[i]
    j, d, t = _walk(seg[i], nx, ny, pts, seg_dir, line.seg_len, line.max_walk)
    rx = nx - pts[j, 0]
    ry = ny - pts[j, 1]
    s = seg_s[j] + t
    c = seg_dir[j, 0] * ry - seg_dir[j, 1] * rx
    dist = math.sqrt(d)
    cross[i] = dist if c >= 0 else -dist
    ds = s - s_near[i]
    if abs(ds) >= 0.5 * length:  # else round(ds / length) is 0 (half to even): ds unchanged
        ds -= length * np.round(ds / length)
    progress[i] += ds
    s_near[i] = s
    seg[i] = j


def _walk(j, nx, ny, pts, seg_dir, seg_len, max_walk):
    """The segment nearest (nx, ny) near segment j, as Centreline.project walks to it: (segment,
    squared distance, position along it).

    From segment j, step to the neighbouring segment (forward first, else backward) while it is
    strictly closer, at most ``max_walk`` steps.
    """
    m = pts.shape[0]
    if j < 0 or j >= m:
        j %= m
    # Neighbours by comparison, not %: integer division is the slowest operation here.
    d, t = _seg_d2(j, nx, ny, pts, seg_dir, seg_len)
    jn = j + 1 if j + 1 < m else 0
    dn, tn = _seg_d2(jn, nx, ny, pts, seg_dir, seg_len)
    step = 0
    if dn < d:
        j, d, t, step = jn, dn, tn, 1
    else:
        jp = j - 1 if j > 0 else m - 1
        dp, tp = _seg_d2(jp, nx, ny, pts, seg_dir, seg_len)
        if dp < d:
            j, d, t, step = jp, dp, tp, -1
    if step != 0:
        for _ in range(max_walk):
            jc = j + step
            if jc == m:
                jc = 0
            elif jc < 0:
                jc = m - 1
            dc, tc = _seg_d2(jc, nx, ny, pts, seg_dir, seg_len)
            if dc < d:
                j, d, t = jc, dc, tc
            else:
                break
    return j, d, t


def _look_texture(i, robots, eye, floor, image, scratch):
    """Render robot i's camera into image[i] from the texture and return its line state (the
    kernels' ``_look``; the analytic family's is ``_look_analytic``: see ``kernel``).

    ``scratch`` is a row of one int32 per pixel (one per thread). Three passes, so that the
    first (pose -> texel index, the arithmetic of ``Camera.render``) has no branch and
    vectorises; the second gathers the texels; the third reads the line state as
    ``perception.states_from_mask`` does.
    """
    whole = _texel_index(i, robots, eye, floor, scratch)
    _gather(i, eye, floor, image, scratch, whole)
    return _line_state(i, eye, image)


def _look_analytic(i, robots, eye, floor, image, scratch):
    """``_look_texture`` from the geometry (``floor`` a ``Geom``): the middle row's line state
    from the edges its pixel loop found (``scratch`` unused)."""
    lft, rgt = _analytic_rows(i, robots, eye, floor, image)
    return _state_of(lft, rgt, eye)


_look = _look_texture   # what the kernels below call (the default family; see ``kernel``)
_sincos = _sincos_portable


def _analytic_rows(i, robots, eye, geom, image):
    """image[i] from the floor's geometry, as ``analytic.render``: each row's reference segment
    walked to (``_along``) from the row before's (the first seeing row's from robot i's
    ``row_seg``, which it updates), then per band the pixels whose quadratic lies within the
    band's bounds."""
    sy, cy = _look_along(i, robots)
    xi = robots.x[i]
    yi = robots.y[i]
    width = eye.width
    half = (width - 1) / 2.0
    pts, tdir = geom.points, geom.seg_dir
    # The walk starts where the robot has moved the last row's segment: as many segments on as
    # its own (``seg``) moved since (_along wraps the sum onto the loop): mostly one test.
    j = robots.row_seg[i] + (robots.seg[i] - robots.row_from[i])
    robots.row_from[i] = robots.seg[i]
    lft, rgt = width, width          # the middle row's line edges: none when it hits nothing
    kept = False                     # whether row_seg holds this frame's first seeing row's
    for r in range(eye.row_x.shape[0]):
        start = r * width
        if not eye.row_any_hit[r]:
            for p in range(width):
                image[i, start + p] = eye.beyond
            continue
        gx, gy0, dy = eye.row_x[r], eye.row_y0[r], eye.row_dy[r]
        ax = xi + cy * gx - sy * gy0
        ay = yi + sy * gx + cy * gy0
        dxp = -sy * dy
        dyp = cy * dy
        mx = ax + half * dxp
        my = ay + half * dyp
        j = _along(j, mx, my, pts, tdir, geom.seg_len, geom.walk)
        if _far_from(j, robots.seg[i], geom.reach, pts.shape[0]):
            # A stale hint (a pose written between frames) can end the walk on another part
            # of the line: walk again from the robot's own segment.
            j = _along(robots.seg[i], mx, my, pts, tdir, geom.seg_len, geom.walk)
        if not kept:
            robots.row_seg[i] = j
            kept = True
        # Both quadratics and a choice without a branch: a row's segment is an arc's or a
        # straight's with no pattern over robots (a branch here was mispredicted).
        ex = ax - geom.cx[j]
        ey = ay - geom.cy[j]
        arc = geom.circle[j]
        qa = dxp * dxp + dyp * dyp if arc else 0.0
        qb_arc = 2.0 * (ex * dxp + ey * dyp)
        qb_line = tdir[j, 0] * dyp - tdir[j, 1] * dxp
        qc_arc = ex * ex + ey * ey
        qc_line = tdir[j, 0] * (ay - pts[j, 1]) - tdir[j, 1] * (ax - pts[j, 0])
        qb = qb_arc if arc else qb_line
        qc = qc_arc if arc else qc_line
        edges = _paint(i, start, j, qa, qb, qc, eye, geom, image)
        if start == eye.row_start:
            lft, rgt = edges
        if not eye.row_all_hit[r]:
            for p in range(width):
                if not eye.hits[start + p]:
                    image[i, start + p] = eye.beyond
            if start == eye.row_start:   # the edges of the pixels left after the misses
                lft, rgt = _edges(i, eye, image)
    return lft, rgt


def _along(j, mx, my, pts, tdir, tlen, max_walk):
    """``analytic.along`` for one point (mx, my) from segment j: the segment whose span its
    projection falls in, walked to one segment at a time (at most ``max_walk``)."""
    m = pts.shape[0]
    if j < 0 or j >= m:
        j %= m
    step = 0
    for _ in range(max_walk):
        t = (mx - pts[j, 0]) * tdir[j, 0] + (my - pts[j, 1]) * tdir[j, 1]
        if t < 0.0:
            if step == 1:
                break
            step = -1
            j = j - 1 if j > 0 else m - 1
        elif t >= tlen[j]:
            if step == -1:
                break
            step = 1
            j = j + 1 if j + 1 < m else 0
        else:
            break
    return j


def _far_from(j, k, reach, m):
    """Whether segments j and k of a loop of m lie more than ``reach`` segments apart."""
    d = abs(j - k)
    return min(d, m - d) > reach


def _paint(i, start, j, qa, qb, qc, eye, geom, image):
    """One row of ``_analytic_rows`` from its quadratic (a p + b) p + c on segment j: each
    pixel's grey, and the pixels left and right of the line (as ``_line_state`` counts them).

    Three bands written out (analytic.BANDS; unused ones are empty), each pixel's quadratic
    in float32 and its grey chosen without a branch in int32 (the greys are whole numbers),
    and the line's edges as integer minima and maxima: the loop vectorises 8 pixels at a time
    (a row of three bands alone in a loop over robots: 84 ns as a loop over the bands, 39 in
    float64, 24 in float32; the edges add 9 ns in int32, 37 in int64). Into a slice of the
    row, indexed from 0: ``image[i, start + p]`` had numba's negative-index fix-up.
    """
    lo, hi, values = geom.lo, geom.hi, geom.value
    lo0, hi0, lo1, hi1, lo2, hi2 = lo[j, 0], hi[j, 0], lo[j, 1], hi[j, 1], lo[j, 2], hi[j, 2]
    v0, v1, v2, base = values[0], values[1], values[2], geom.base
    a32, b32, c32 = np.float32(qa), np.float32(qb), np.float32(qc)
    line_max = np.int32(eye.line_max)
    pix = geom.pixel
    width = eye.width
    row = image[i, start:start + width]
    first, last = np.int32(width), np.int32(-1)     # int32: as in ``_edges``
    none_first, none_last = first, last
    for p in range(width):
        q = (a32 * pix[p] + b32) * pix[p] + c32
        v = base
        v = v0 if (lo0 <= q) & (q <= hi0) else v
        v = v1 if (lo1 <= q) & (q <= hi1) else v
        v = v2 if (lo2 <= q) & (q <= hi2) else v
        row[p] = np.uint8(v)
        on = v <= line_max
        k = np.int32(p)
        first = min(first, k if on else none_first)
        last = max(last, k if on else none_last)
    return int(first), width - 1 - int(last)


def _texel_index(i, robots, eye, floor, scratch):
    """scratch[p]: the floor texel pixel p of robot i sees (row-major), -1 if none; whether
    every pixel sees one.

    As ``Camera.render``: each image row's texel coordinates step from its first pixel's. When
    both ends of a row lie on the texture, so does every pixel between them (the coordinates are
    monotone along the row), and the pass needs no per-pixel test.
    """
    x_min, y_max, texel = floor.x_min, floor.y_max, floor.texel
    fh, fw = floor.image.shape
    fhf = float(fh)
    fwf = float(fw)
    sy, cy = _look_along(i, robots)
    xi = robots.x[i]
    yi = robots.y[i]
    width = eye.width
    last = float(width - 1)
    pix = eye.pixel      # p as float64 from a table: numba converts int64 p one lane at a time
    whole = True
    for r in range(eye.row_x.shape[0]):
        gx, gy0, dy = eye.row_x[r], eye.row_y0[r], eye.row_dy[r]
        col0 = (xi + cy * gx - sy * gy0 - x_min) / texel
        row0 = (y_max - (yi + sy * gx + cy * gy0)) / texel
        dc = (-sy * dy) / texel
        dr = (-cy * dy) / texel
        c_a, c_b = np.floor(col0), np.floor(col0 + last * dc)
        r_a, r_b = np.floor(row0), np.floor(row0 + last * dr)
        base = r * width
        if (eye.row_all_hit[r] and min(c_a, c_b) >= 0.0 and max(c_a, c_b) < fwf
                and min(r_a, r_b) >= 0.0 and max(r_a, r_b) < fhf):
            for p in range(width):
                q = pix[p]
                scratch[base + p] = np.int32(np.floor(row0 + q * dr) * fwf
                                             + np.floor(col0 + q * dc))
        else:
            _texel_index_tested(base, col0, dc, row0, dr, eye, fwf, fhf, scratch)
            whole = False
    return whole


def _texel_index_tested(base, col0, dc, row0, dr, eye, fwf, fhf, scratch):
    """One row of ``_texel_index`` that leaves the texture or has pixels that hit nothing:
    each pixel tested (in float: NaN and far-off positions fail, as in ``Floor.texels``)."""
    hits, pix = eye.hits, eye.pixel
    for p in range(eye.width):
        fc = np.floor(col0 + pix[p] * dc)
        fr = np.floor(row0 + pix[p] * dr)
        inside = (fc >= 0.0) & (fc < fwf) & (fr >= 0.0) & (fr < fhf) & hits[base + p]
        scratch[base + p] = np.int32(fr * fwf + fc) if inside else np.int32(-1)


def _gather(i, eye, floor, image, scratch, whole):
    """image[i]: the texels of scratch, the grey beyond the floor where there is none (no test
    when the ``whole`` row lies on the floor)."""
    # The flat view comes built (a reshape here, once a robot, made the gather 18 ns slower),
    # and the indices unsigned: a signed one gets numba's negative-index fix-up at every read.
    flat = floor.flat
    if whole:
        for p in range(image.shape[1]):
            image[i, p] = flat[np.uint32(scratch[p])]
        return
    for p in range(image.shape[1]):
        k = scratch[p]
        image[i, p] = flat[np.uint32(k)] if k >= 0 else eye.beyond


def _line_state(i, eye, image):
    """perception.states_from_mask of robot i's middle row."""
    lft, rgt = _edges(i, eye, image)
    return _state_of(lft, rgt, eye)


def _edges(i, eye, image):
    """The pixels left and right of the line in robot i's middle row (the width, both, when
    the row has no line pixel)."""
    # The first and the last line pixel as a min and a max over a slice of the row (indices
    # from 0: numba adds no negative-index fix-up, which stops the vectorising), in int32: 8
    # lanes a vector, where int64 has no vector min or max, and uint8 did not vectorise on this
    # machine's numba (45 ns per robot in uint8, 10 ns in int32, alone in a loop over robots).
    width = eye.width
    row = image[i, eye.row_start:eye.row_start + width]
    line_max = np.uint8(eye.line_max)
    first, last = np.int32(width), np.int32(-1)
    none_first, none_last = first, last
    for q in range(width):
        on = row[q] <= line_max
        k = np.int32(q)
        first = min(first, k if on else none_first)
        last = max(last, k if on else none_last)
    return int(first), width - 1 - int(last)


def _state_of(lft, rgt, eye):
    """perception.states_from_mask of a row with lft pixels left of the line and rgt right of it
    (both the width when there is no line)."""
    width, bounds = eye.width, eye.bounds
    middle = (lft + (width - rgt)) / 2.0
    st = 0
    for b in range(bounds.shape[0]):
        st += middle > bounds[b]
    edge = width * (99.0 / 100.0)
    return eye.lost if (lft >= edge) | (rgt >= edge) else st


def _step(lo, hi, wheels, robots, drive, eye, floor, line, move, out, scratch, lanes, rewards,
          max_steps):
    """One frame for robots lo..hi-1: drive (when ``move``), render, perceive, and the frame's
    reward, lost and truncated flags into ``out`` (truncated: ``steps >= max_steps`` after a
    move, not lost).

    ``scratch`` is this call's row of int32 per pixel and ``lanes`` its row of ``LANE_ROW``
    doubles: calls on disjoint ranges with their own rows run concurrently on several threads
    (the kernels release the GIL). Robots are counted in uint64 here and in ``_step_auto``:
    every array read by a signed index gets numba's negative-index fix-up (the vector env
    1.04 x without them, alternating).
    """
    steps = robots.steps
    image, state, reward, lost, truncated = out.image, out.state, out.reward, out.lost, out.truncated
    if move:  # three loops (see _step_auto), and the look loop alone vectorises better
        _drive_range(np.uint64(lo), np.uint64(hi), wheels, robots, drive, lanes)
        for i in range(np.uint64(lo), np.uint64(hi)):
            _project(i, robots, line)
    for i in range(np.uint64(lo), np.uint64(hi)):
        st = _look(i, robots, eye, floor, image, scratch)
        state[i] = st
        _where(i, robots, line, out)
        reward[i] = rewards[st]
        gone = st == eye.lost
        lost[i] = gone
        truncated[i] = move and steps[i] >= max_steps and not gone


def _where(i, robots, line, out):
    """Robot i's progress, cross-track and whole laps (``Simulator.where``'s numbers) into
    ``out``: written while the robot is in the caches, where the env's copies afterwards took
    25 us a step at N = 4096."""
    p = robots.progress[i]
    out.progress[i] = p
    out.cross[i] = robots.cross[i]
    out.laps[i] = np.int64(np.floor(p / line.length))


def _restart(i, start, robots):
    """``Simulator.reset`` of robot i at its start (``start``'s entry i): steps, progress and
    odometer 0, the drivetrain at rest (``robot.Drivetrain.reset``), the start's projection
    onto the line."""
    robots.x[i] = start.x[i]
    robots.y[i] = start.y[i]
    robots.yaw[i] = start.yaw[i]
    robots.steps[i] = 0
    robots.progress[i] = 0.0
    robots.odometer[i] = 0.0
    buf = robots.buf
    for j in range(buf.shape[1]):
        buf[i, j, 0] = 0.0
        buf[i, j, 1] = 0.0
    for arr in (robots.recv, robots.applied, robots.w):
        arr[i, 0] = 0.0
        arr[i, 1] = 0.0
    robots.s_near[i] = start.s_near[i]
    robots.cross[i] = start.cross[i]
    robots.seg[i] = start.seg[i]
    robots.row_seg[i] = start.seg[i]
    robots.row_from[i] = start.seg[i]


def _step_auto(lo, hi, actions, again, table, start, robots, drive, eye, floor, line, out,
               scratch, lanes, rewards, max_steps):
    """The vector env's step with its autoreset (NEXT_STEP) for robots lo..hi-1: robots
    ``again`` (their episode ended in the last step) are reset at their ``start``, the others drive
    at wheel speeds ``table[actions[i]]``; then all are rendered and perceived as ``_step``
    does. A reset robot's reward is 0, and it is neither lost nor truncated.

    The same numbers as ``_step`` with every robot driving (the reset ones at the stop
    command), followed by ``Simulator.reset`` of the reset ones: a reset overwrites all the
    state a drive changes, so their drive is skipped.

    Returns False, having changed nothing, when an action of lo..hi-1 is not a row of
    ``table`` (the caller's range check, in one vectorised pass here: 1 us, where numpy's
    took 13 us after a step), else True.
    """
    if _outside(actions, lo, hi, table.shape[0]):
        return False
    steps = robots.steps
    image, state, reward, lost, truncated = out.image, out.state, out.reward, out.lost, out.truncated
    _drive_auto(np.uint64(lo), np.uint64(hi), actions, again, table, start, robots, drive, lanes)
    # The projection in a loop of its own: after its robot's drive in one loop, it waited for
    # that drive's last arc; alone, the walks of neighbouring robots overlap (the vector env
    # 1.054 x and 1.061 x, scripts/ab_vector_env.py --rounds 15).
    for i in range(np.uint64(lo), np.uint64(hi)):
        if not again[i]:
            _project(i, robots, line)
    for i in range(np.uint64(lo), np.uint64(hi)):
        st = _look(i, robots, eye, floor, image, scratch)
        state[i] = st
        _where(i, robots, line, out)
        if again[i]:
            reward[i] = 0.0
            lost[i] = False
            truncated[i] = False
        else:
            reward[i] = rewards[st]
            gone = st == eye.lost
            lost[i] = gone
            truncated[i] = steps[i] >= max_steps and not gone
    return True


def _outside(actions, lo, hi, rows):
    """Whether an action of lo..hi-1 lies outside 0..rows-1 (a negative one wraps, unsigned,
    past rows)."""
    bad = False
    for i in range(np.uint64(lo), np.uint64(hi)):
        bad |= np.uint64(actions[i]) >= np.uint64(rows)
    return bad


def _step_auto_threads(parts, actions, again, table, start, robots, drive, eye, floor, line, out,
                       scratch, lanes, rewards, max_steps):
    """``_step_auto`` over ``parts`` equal ranges of robots in parallel, as ``_step_threads``
    (all actions checked first: False, nothing changed, when one is not a row of ``table``)."""
    n = actions.shape[0]
    if _outside(actions, 0, n, table.shape[0]):
        return False
    for k in numba.prange(parts):
        step_auto(n * k // parts, n * (k + 1) // parts, actions, again, table, start, robots,
                  drive, eye, floor, line, out, scratch[k], lanes[k], rewards, max_steps)
    return True


def _step_threads(parts, wheels, robots, drive, eye, floor, line, move, out, scratch, lanes,
                  rewards, max_steps):
    """``_step`` over ``parts`` equal ranges of robots in parallel (numba's threads), range k
    with scratch row k."""
    n = wheels.shape[0]
    for k in numba.prange(parts):
        step(n * k // parts, n * (k + 1) // parts, wheels, robots, drive, eye, floor, line, move,
             out, scratch[k], lanes[k], rewards, max_steps)


def _step_one(a, table, robots, drive, eye, floor, line, image, scratch, rewards, max_steps):
    """``_step`` of robot 0 alone at action ``a`` (wheel speeds ``table[a]``), its results as
    numbers: (state, reward, lost, truncated, progress, cross-track). One env's fast path."""
    _robot_step(0, table[a, 0], table[a, 1], robots, drive, line, True)
    st = _look(0, robots, eye, floor, image, scratch)
    gone = st == eye.lost
    return (st, rewards[st], gone, robots.steps[0] >= max_steps and not gone, robots.progress[0],
            robots.cross[0])


def _look_some(idx, robots, eye, floor, image, state, scratch):
    """Render and perceive only robots ``idx`` (after a reset of some robots)."""
    for k in range(idx.shape[0]):
        i = idx[k]
        state[i] = _look(i, robots, eye, floor, image, scratch)


def _rejects(raw, count, actions, reject_below):
    """Whether a 32-bit half of ``raw[count:]`` is one numpy's Lemire method would redraw."""
    low = np.uint64(0xFFFFFFFF)
    for w in range(count, raw.shape[0]):
        for half in (raw[w] & low, raw[w] >> np.uint64(32)):
            if (half * actions) & low < reject_below:
                return True
    return False


def _greedy(q, s):
    """The first action of the largest Q[s] (``QTable.greedy``'s choice)."""
    a = 0
    for j in range(1, q.shape[1]):
        if q[s, j] > q[s, a]:
            a = j
    return a


def _qlearning_run(q, alpha, gamma, epsilon, explore_u, random_a, raw, reject_below, restart,
                   start, action_wheels, rewards, max_steps, state0, robots, drive, eye, floor,
                   line, image, scratch):
    """Robot 0 learns until its line is lost, the step limit, or the random draws run out.

    The same algorithm as ``training.train_qlearning`` (its reference): with the draws u, k of
    step t, act k if u < epsilon else argmax Q[s]; drive; update Q[s, a] with the new state's
    reward, bootstrapping unless the line was lost. Returns (steps taken, end, summed reward,
    last state); end is 0 when the draws ran out, 1 when lost, 2 when truncated, 3 when ``raw``
    holds a rejected draw (nothing changed: the caller draws with numpy instead).

    The draws are ``explore_u`` and ``random_a``, or, where ``raw`` is not empty, made here from
    the generator's raw 64-bit words as numpy's ``random(c)`` and ``integers(0, A, c)`` make them
    (``qlearning.RawDraws``): c words for the uniforms (the top 53 bits), then c // 2 words
    whose 32-bit halves, low first, give the actions by Lemire's method (x * A >> 32). A half
    whose x * A mod 2**32 lies below ``reject_below`` would have been redrawn by numpy, so a
    chunk with one is handed back (about once in a million episodes). ``restart`` first puts the
    robot at ``start`` (``Simulator.reset``'s numbers) and renders it; else it is at ``state0``.
    """
    steps = robots.steps
    fast = raw.shape[0] > 0
    count = raw.shape[0] // 3 * 2 if fast else explore_u.shape[0]
    actions = np.uint64(q.shape[1])
    low = np.uint64(0xFFFFFFFF)
    if fast and _rejects(raw, count, actions, reject_below):
        return 0, 3, 0.0, state0
    if restart:
        _restart(0, start, robots)
        s = _look(0, robots, eye, floor, image, scratch)
    else:
        s = state0
    ret = 0.0
    lost = eye.lost
    for t in range(count):
        if fast:
            u = (raw[t] >> np.uint64(11)) * (1.0 / 9007199254740992.0)
        else:
            u = explore_u[t]
        if u < epsilon:
            if fast:
                x = (raw[count + t // 2] >> np.uint64(32 * (t & 1))) & low
                a = np.int64((x * actions) >> np.uint64(32))
            else:
                a = random_a[t]
        else:
            a = _greedy(q, s)
        _robot_step(0, action_wheels[a, 0], action_wheels[a, 1], robots, drive, line, True)
        s2 = _look(0, robots, eye, floor, image, scratch)
        r = rewards[s2]
        ret += r
        target = r
        if s2 != lost:
            target += gamma * q[s2, _greedy(q, s2)]
        q[s, a] = (1.0 - alpha) * q[s, a] + alpha * target
        s = s2
        if s2 == lost:
            return t + 1, 1, ret, s
        if steps[0] >= max_steps:
            return t + 1, 2, ret, s
    return count, 0, ret, s


# The inlined helpers (every function a kernel calls for a robot but the portable sine, which
# is called: see below), and the kernels that ``kernel`` hands out.
_HELPERS = ("_sincos_libm", "_sincos_reduced", "_arc", "_grip", "_wrap", "_slots", "_heading",
            "_known", "_look_along", "_settled_until", "_wheel_substep", "_drive_dynamic",
            "_drive", "_lanes_ok", "_lane_load", "_lane_runs", "_lane_arc", "_lane_stored",
            "_drive_range", "_drive_auto", "_seg_d2", "_walk", "_project", "_along", "_far_from",
            "_edges", "_paint", "_analytic_rows", "_robot_step", "_texel_index_tested",
            "_texel_index", "_gather", "_state_of", "_line_state", "_look_texture",
            "_look_analytic", "_restart", "_outside", "_where", "_rejects", "_greedy")
_KERNELS = ("step", "step_auto", "qlearning_run", "look_some", "step_one")
_THREADED = ("step_threads", "step_auto_threads")

_FAMILIES: dict = {}
# numba, its options and the module's own kernels (``kernel``): set by ``_jit`` when first needed
numba = _opts = _threads = None
_JIT_LOCK = threading.Lock()
step = step_auto = qlearning_run = look_some = step_one = step_threads = step_auto_threads = None


def _jit() -> None:
    """Import numba and wrap the kernels and their helpers in its ``njit`` (they compile when
    first called, or load from numba's cache): at the first kernel that needs numba."""
    with _JIT_LOCK:   # two threads' first kernels (a ROS node's) must not wrap them twice
        if numba is None and AVAILABLE:
            _wrap_in_njit(globals())


def _wrap_in_njit(g: dict) -> None:
    import numba
    # _nrt=False: no reference counting of arrays. The kernels allocate nothing, and numba's
    # atomic incref/decref of the arrays used in branches made a segment test 35 ns, not 3 ns.
    opts = dict(cache=True, nogil=True, _nrt=False)
    g.update(_opts=opts, _threads=dict(parallel=True, cache=True, nogil=True))
    # Inlined, every helper: the dynamic drivetrain called (not inlined) read its parameters
    # again for every robot (drivetrain 122 -> 85 ns per robot; each kernel that drives now
    # compiles it, about 8 s).
    for name in _HELPERS:
        g[name] = numba.njit(inline="always", **opts)(g[name])
    # Called, not inlined: inlined at each of a kernel's sines it doubled the first
    # compilation of the default kernels (31 -> 62 s) for no speed beyond noise (0.98 x, 1.03 x).
    g["_sincos_portable"] = numba.njit(**opts)(_sincos_portable)
    # Called, with numpy's error model: its divisions get no zero test (a branch each, which
    # the vectoriser cannot take); the helpers it calls are inlined into its loop.
    g["_lanes_frame"] = numba.njit(error_model="numpy", **opts)(_lanes_frame)
    g["_look"], g["_sincos"] = g["_look_texture"], g["_sincos_portable"]
    for name in _KERNELS:
        g[name] = numba.njit(**opts)(g["_" + name])
    for name in _THREADED:
        g[name] = numba.njit(**g["_threads"])(g["_" + name])
    g["numba"] = numba   # last: what says it is done


def _family(analytic: bool, portable: bool) -> dict:
    """The kernels of one renderer and one sine (see ``kernel``), compiled when first used.

    Each is a copy of the module's Python function over a globals dict in which ``_look`` is
    the renderer's and ``_sincos`` the chosen sine, with every helper copied over the same dict
    so that the helpers it inlines see the same choice. A choice made at compile time: a branch
    on a flag in every kernel made the portable sines 5 % slower (both versions in one process,
    alternating), and one family with the renderer as a branch doubled the first compilation
    (25 -> 48 s); numba's inlined overloads, which could have chosen by type, dropped the
    caller's drive loop here.
    """
    key = (analytic, portable)
    if key in _FAMILIES:
        return _FAMILIES[key]
    g = dict(globals())
    tag = _tag(analytic, portable)   # its own names, hence its own cache files

    def copy(name: str, **jit):
        fn = globals()[name]
        fn = getattr(fn, "py_func", fn)
        dup = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
        dup.__qualname__ = fn.__qualname__ + tag   # its own cache files
        return numba.njit(**jit)(dup)

    for name in _HELPERS:
        g[name] = copy(name, inline="always", **_opts)
    g["_look"] = g["_look_analytic" if analytic else "_look_texture"]
    g["_sincos"] = g["_sincos_portable" if portable else "_sincos_libm"]
    g["_PORTABLE"] = portable
    fam = {name: copy("_" + name, **_opts) for name in _KERNELS}
    g.update(step=fam["step"], step_auto=fam["step_auto"])   # what the threaded ones call
    fam.update({name: copy("_" + name, **_threads) for name in _THREADED})
    _FAMILIES[key] = fam
    return fam


def kernel(name: str, analytic: bool = False, portable: bool = True):
    """The compiled kernel ``name`` (``step``, ``step_threads``, ``step_auto``,
    ``step_auto_threads``, ``qlearning_run``, ``look_some``, ``step_one``) of the texture
    renderer or of the analytic one (which takes a ``Geom`` for its ``floor``), with libm's
    sines and cosines or trig's own (``portable``). The default family (texture, portable) is
    the module's own kernels."""
    _jit()
    if not analytic and portable:
        return globals()[name]
    return _family(analytic, portable)[name]


def _tag(analytic: bool, portable: bool) -> str:
    """A family's name: "" for the module's own (texture, portable)."""
    if not analytic and portable:
        return ""
    return ("_analytic" if analytic else "") + ("_portable" if portable else "_libm")


def bind_named(name: str, analytic: bool, portable: bool, *args):
    """``bind(kernel(name, analytic, portable), *args)``, but a serial kernel from its module
    built ahead of time when there is one, or can be built now (aot.py): without numba."""
    from linefollow.engines.core import aot
    if AVAILABLE and name in _KERNELS:
        tag = _tag(analytic, portable)
        fn = aot.load(name, tag, args) or aot.build(
            name, tag, args, lambda: kernel(name, analytic, portable).py_func,
            before=lambda: _note_compiling(ahead=True))
        if fn is not None:
            return fn
    return bind(kernel(name, analytic, portable), *args)
