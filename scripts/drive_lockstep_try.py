"""A tried and rejected drivetrain: robots in lock-step through the frame's sub-steps, so that
the compiler vectorises across robots, with the default's bytes.

    NUMBA_NUM_THREADS=1 .venv/bin/python scripts/drive_lockstep_try.py [--frames 200]

The robot-by-robot drivetrain (``_kernels._drive_dynamic``; the step's lanes, which came after
this, hand it the frames they do not take) runs one robot at a time and skips the
sub-steps in which its wheels already turn at the applied command; which ones those are
changes from robot to robot, so its branches are hard to predict. Here blocks of LANES robots
go through every sub-step together, each branch a select: the wheels, the pending arc, and
the arc's sines by ``_kernels._sincos_reduced`` (no call, so the loop over robots vectorises:
8 doubles wide with AVX-512). A robot whose wheels do not change computes the same numbers
again, so the result is the default's to the bit: the script checks that on every recorded
frame, then times both from the same recorded states (``profile_step._in_situ``, ns per robot
and frame, CPU time of the thread). docs/benchmarks.md has its figures.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numba
import numpy as np

from linefollow.config import SimConfig
from linefollow.engines.core import _kernels as K
from linefollow.engines.core.simulator import Simulator
from linefollow.world import trig
from linefollow.world.track import race_city

sys.path.insert(0, os.path.dirname(__file__))
import profile_step as P  # noqa: E402  (its recorded states and in-situ timing)

LANES = 64
# Each lane's state: one row of LANES doubles per field in one array, at offsets known when
# compiling (unsigned: no negative-index fix-up), so the vectoriser sees that rows do not
# overlap; the integer ones (sub-step counts) are exact as doubles.
FIELDS = "x y th s0 c0 odo pv pw w0 w1 a0 a1 r0 r1 rb0 rb1 cnt tick read".split()
(X, Y, TH, S0, C0, ODO, PV, PW, W0, W1, A0, A1, R0, R1, RB0, RB1, CNT, TICK, READ) = (
    np.uint64(k * LANES) for k in range(len(FIELDS)))
UL = np.uint64(LANES)
_OPTS = dict(cache=False, nogil=True, _nrt=False)


@numba.njit(inline="always", **_OPTS)
def _arc(x, y, th, s0, c0, odo, v, om, dur):
    """``_kernels._arc`` as selects, and whether its heading left ``_sincos_reduced``'s range."""
    turn = om * dur
    th1 = th + turn
    s1, c1 = K._sincos_reduced(th1)
    straight = abs(turn) < 1e-9
    keep = straight & (th1 == th)
    s1 = s0 if keep else s1
    c1 = c0 if keep else c1
    q = v / om
    nx = x + v * dur * c0 if straight else x + q * (s1 - s0)
    ny = y + v * dur * s0 if straight else y - q * (c1 - c0)
    return nx, ny, th1, s1, c1, odo + abs(v) * dur, not (abs(th1) <= trig.LIMIT)


@numba.njit(inline="always", **_OPTS)
def _load(lo, hi, wheels, robots, drive, st):
    """The lanes' state from robots lo..hi-1 (spare lanes copy robot lo, and are not stored),
    the frame's command queued as ``_drive_dynamic`` does."""
    buf, steps = robots.buf, robots.steps
    k, d, nbuf, p, cap = drive.k, drive.d, drive.nbuf, drive.p, drive.cap
    for lane in range(LANES):
        i = lo + lane if lo + lane < hi else lo
        m = steps[i]
        mb, ds, tick = K._slots(m, nbuf, d, k, p)
        if lo + lane < hi:
            buf[i, mb, 0] = min(max(drive.gain_r * wheels[i, 0], -cap), cap)
            buf[i, mb, 1] = min(max(drive.gain_l * wheels[i, 1], -cap), cap)
        st[RB0 + lane], st[RB1 + lane] = buf[i, ds, 0], buf[i, ds, 1]
        st[READ + lane], st[TICK + lane] = float(drive.rr if m >= d else k), float(tick)
        st[R0 + lane], st[R1 + lane] = robots.recv[i, 0], robots.recv[i, 1]
        st[A0 + lane], st[A1 + lane] = robots.applied[i, 0], robots.applied[i, 1]
        st[W0 + lane], st[W1 + lane] = robots.w[i, 0], robots.w[i, 1]
        st[X + lane], st[Y + lane], st[TH + lane] = robots.x[i], robots.y[i], robots.yaw[i]
        st[ODO + lane], st[PV + lane], st[PW + lane], st[CNT + lane] = (
            robots.odometer[i], 0.0, 0.0, 0.0)


@numba.njit(error_model="numpy", **_OPTS)   # no zero-division checks: a branch each
def _substeps(st, drive):
    """Every lane through the frame's sub-steps; True when a heading left the reduced sines'
    range (the caller then drives those robots the default way)."""
    alpha, max_dw, ground, lat = drive.alpha, drive.max_dw, drive.ground, drive.lat
    wr, ws, h, p = drive.wheel_radius, drive.wheel_separation, drive.h, float(drive.p)
    bad = False
    for lane in range(UL):
        st[S0 + lane], st[C0 + lane] = K._sincos_reduced(st[TH + lane])
        bad |= not (abs(st[TH + lane]) <= trig.LIMIT)
    for j in range(drive.k):
        fj = float(j)
        for lane in range(UL):
            # Every load first: a load under a select becomes a load from a selected address,
            # which the vectoriser refuses ("unsafe indirect dependence").
            rb0, rb1, q0, q1 = st[RB0 + lane], st[RB1 + lane], st[R0 + lane], st[R1 + lane]
            o0, o1, tick = st[A0 + lane], st[A1 + lane], st[TICK + lane]
            w0, w1, pv, pw = st[W0 + lane], st[W1 + lane], st[PV + lane], st[PW + lane]
            x, y, th, s0, c0 = st[X + lane], st[Y + lane], st[TH + lane], st[S0 + lane], st[
                C0 + lane]
            odo, cnt = st[ODO + lane], st[CNT + lane]
            got = fj == st[READ + lane]
            r0 = rb0 if got else q0
            r1 = rb1 if got else q1
            at = fj == tick
            a0 = r0 if at else o0
            a1 = r1 if at else o1
            n0 = w0 + min(max((a0 - w0) * alpha, -max_dw), max_dw)
            n1 = w1 + min(max((a1 - w1) * alpha, -max_dw), max_dw)
            v = ground * (wr * (n0 + n1) / 2.0)
            om = ground * (wr * (n0 - n1) / ws)
            om = math.copysign(lat / abs(v), om) if abs(v * om) > lat else om
            new = (j > 0) & ((v != pv) | (om != pw))
            nx, ny, nth, ns, nc, nodo, out = _arc(x, y, th, s0, c0, odo, pv, pw, cnt * h)
            bad |= out & new
            st[X + lane] = nx if new else x
            st[Y + lane] = ny if new else y
            st[TH + lane] = nth if new else th
            st[S0 + lane] = ns if new else s0
            st[C0 + lane] = nc if new else c0
            st[ODO + lane] = nodo if new else odo
            st[CNT + lane] = 1.0 if new else cnt + 1.0
            st[TICK + lane] = tick + p if at else tick
            st[PV + lane], st[PW + lane], st[W0 + lane], st[W1 + lane] = v, om, n0, n1
            st[A0 + lane], st[A1 + lane], st[R0 + lane], st[R1 + lane] = a0, a1, r0, r1
    for lane in range(UL):
        nx, ny, nth, ns, nc, nodo, out = _arc(
            st[X + lane], st[Y + lane], st[TH + lane], st[S0 + lane], st[C0 + lane],
            st[ODO + lane], st[PV + lane], st[PW + lane], st[CNT + lane] * h)
        st[X + lane], st[Y + lane], st[TH + lane] = nx, ny, nth
        st[S0 + lane], st[C0 + lane], st[ODO + lane] = ns, nc, nodo
        bad |= out
    return bad


@numba.njit(inline="always", **_OPTS)
def _store(lo, hi, robots, st):
    """The lanes' state back into robots lo..hi-1, as the end of ``_drive_dynamic``."""
    for lane in range(hi - lo):
        i = lo + lane
        th = st[TH + lane]
        robots.x[i], robots.y[i], robots.yaw[i] = st[X + lane], st[Y + lane], K._wrap(th)
        K._known(i, th, st[S0 + lane], st[C0 + lane], robots)
        robots.odometer[i] = st[ODO + lane]
        robots.recv[i, 0], robots.recv[i, 1] = st[R0 + lane], st[R1 + lane]
        robots.applied[i, 0], robots.applied[i, 1] = st[A0 + lane], st[A1 + lane]
        robots.w[i, 0], robots.w[i, 1] = st[W0 + lane], st[W1 + lane]
        robots.steps[i] += 1


@numba.njit(**_OPTS)
def drive_lockstep(wheels, robots, drive, st):
    """``_drive_dynamic`` of every robot at ``wheels``, LANES robots at a time."""
    n = wheels.shape[0]
    for lo in range(0, n, LANES):
        hi = min(lo + LANES, n)
        _load(lo, hi, wheels, robots, drive, st)
        if _substeps(st, drive):   # a heading beyond trig.LIMIT or NaN: the default way
            for i in range(lo, hi):   # (it queues the same command again)
                K._drive_dynamic(i, wheels[i, 0], wheels[i, 1], robots, drive)
                robots.steps[i] += 1
        else:
            _store(lo, hi, robots, st)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    K._jit()   # the helpers as numba functions (the simulator may load its kernels built ahead)
    n = 4096
    sim = Simulator(race_city(), n, SimConfig())
    sim.reset()
    rec = P._recorded(sim, args.frames, np.random.default_rng(0))
    robots, drive = sim._kargs[0], sim._kargs[1]
    st = np.zeros(len(FIELDS) * LANES)
    for state, wheels in rec:
        for a, b in zip(robots, state, strict=True):
            a[...] = b
        P._drive_all(wheels, robots, drive)
        want = [a.copy() for a in robots]
        for a, b in zip(robots, state, strict=True):
            a[...] = b
        drive_lockstep(wheels, robots, drive, st)
        for name, a, b in zip(robots._fields, robots, want, strict=True):
            if a.tobytes() != b.tobytes():
                sys.exit(f"the lock-step drive changed {name}")
    print(f"the same bytes as the default on {len(rec)} frames of N = {n}")
    asm = _substeps.inspect_asm(_substeps.signatures[0])
    print(f"vectorised: {asm.count('zmm')} zmm and {asm.count('ymm')} ymm operands")
    timed = {"default (one robot at a time)": lambda w: P._drive_all(w, robots, drive),
             f"lock-step ({LANES} robots)": lambda w: drive_lockstep(w, robots, drive, st)}
    print("| drivetrain | ns per robot and frame, 3 passes |\n|---|---|")
    ns = {k: [P._in_situ(rec, robots, lambda w: None, f, n) for _ in range(3)]
          for k, f in timed.items()}
    for k, v in ns.items():
        print(f"| {k} | {', '.join(f'{x:.1f}' for x in v)} |")


if __name__ == "__main__":
    main()
