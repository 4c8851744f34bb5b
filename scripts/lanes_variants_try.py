"""Variants of the drivetrain's lanes (``_kernels._lanes_frame``) against the default, in situ.

    NUMBA_NUM_THREADS=1 .venv/bin/python scripts/lanes_variants_try.py [--rounds 9]

Each variant is ``_kernels._drive_range`` compiled over a globals dict whose ``_lanes_frame``
is the variant's. The script first checks that a variant gives the default's bytes (every
robot array after each of 200 recorded frames), then times the step's drivetrain of 4096
robots over those frames (``profile_step._in_situ``: CPU time of the thread), the variants in
alternating order, and prints each one's median ns per robot and the median of its rounds'
speed against the default (above 1: faster). ``copy`` is the default compiled the same way.

Variants (none of them faster on both kinds of vector; docs/benchmarks.md, "Tried and
rejected"): ``split``, the frame in two loops over the lanes (the wheels' sub-steps and the
runs, then the three arcs: fewer values live at once, where AVX2 has 16 vector registers and
AVX-512 32); ``arcs``, the same with each arc in a loop of its own; ``quadrant``, the sines'
quadrant in doubles (AVX2 has no vector conversion to 64-bit integers); ``two``, two arcs a
lane in the vectorised loop and the third after it, for the lanes that have one. An AVX2 build
on an AVX-512 host: ``NUMBA_CPU_NAME=znver3``, ``NUMBA_CPU_FEATURES`` with every ``avx512*``
off, ``LINEFOLLOW_AOT=0`` and an empty ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import profile_step as P  # noqa: E402

from linefollow.engines.core import _kernels as K  # noqa: E402

# What the variants read (compiled over a copy of _kernels' globals: ``variant``).
from linefollow.engines.core._kernels import (  # noqa: E402
    _LA0,
    _LA1,
    _LC0,
    _LF0,
    _LF1,
    _LFC,
    _LFODO,
    _LFS,
    _LFTH,
    _LFX,
    _LFY,
    _LGOOD,
    _LODO,
    _LR0,
    _LR1,
    _LS0,
    _LT0,
    _LTH,
    _LW0,
    _LW1,
    _LX,
    _LY,
    _lane_arc,
    _lane_runs,
    _wheel_substep,
)
from linefollow.world import trig  # noqa: E402

N = 4096
_JIT = dict(cache=False, nogil=True, _nrt=False)
# The runs between the variants' loops, in rows after _kernels' own
_EXTRA = "v0 o0 ca v1 o1 cb vc oc cc".split()
(_Xv0, _Xo0, _Xca, _Xv1, _Xo1, _Xcb, _Xvc, _Xoc, _Xcc) = (
    np.uint64(K.LANE_ROW + j * K.LANES) for j in range(len(_EXTRA)))


def _runs_pass(count, st, drive):
    """The default's first half: each lane's wheels, its three runs and whether it is usual."""
    k = drive.k
    for lane in range(count):
        r0, r1, t0 = st[_LR0 + lane], st[_LR1 + lane], st[_LT0 + lane]
        a0, a1, w0, w1 = st[_LA0 + lane], st[_LA1 + lane], st[_LW0 + lane], st[_LW1 + lane]
        first = t0 == 0.0
        n0, n1, v0, o0 = _wheel_substep(w0, w1, r0 if first else a0, r1 if first else a1,
                                        drive, False)
        q0, q1, v1, o1 = _wheel_substep(n0, n1, r0, r1, drive, False)
        u0, u1, v2, o2 = _wheel_substep(q0, q1, r0, r1, drive, False)
        same = (r0 == a0) & (r1 == a1)
        at_n, at_q = (n0 == r0) & (n1 == r1), (q0 == r0) & (q1 == r1)
        one = first | same
        two = (not one) & (not at_q)
        usual = (a0 == w0) & (a1 == w1) & (t0 < k) & (at_n if first else (
            same | at_q | ((u0 == r0) & (u1 == r1) & (t0 + 1.0 < k))))
        ca, cb, cc, vc, oc = _lane_runs(one, two, t0, k, v0, o0, v1, o1, v2, o2)
        st[_Xv0 + lane], st[_Xo0 + lane], st[_Xca + lane] = v0, o0, ca
        st[_Xv1 + lane], st[_Xo1 + lane], st[_Xcb + lane] = v1, o1, cb
        st[_Xvc + lane], st[_Xoc + lane], st[_Xcc + lane] = vc, oc, cc
        st[_LGOOD + lane] = 1.0 if usual else 0.0
        st[_LF0 + lane] = n0 if one else (q0 if at_q else u0)
        st[_LF1 + lane] = n1 if one else (q1 if at_q else u1)


def _lane_start(st, lane):
    """Lane ``lane``'s pose, odometer, sine and cosine, and whether its frame is a usual one."""
    return (st[_LX + lane], st[_LY + lane], st[_LTH + lane], st[_LS0 + lane], st[_LC0 + lane],
            st[_LODO + lane], st[_LGOOD + lane] != 0.0)


def _lane_arcs(x, y, th, s0, c0, odo, ok, runs, h):
    """The arcs of ``runs`` ((v, omega, sub-steps) each) in turn, as ``_lanes_frame``'s loop."""
    for v, om, c in runs:
        nx, ny, nth, ns, nc, nodo = _lane_arc(x, y, th, s0, c0, odo, v, om, c * h)
        run = c > 0.0
        ok &= (not run) | (abs(nth) <= trig.LIMIT)
        x, y, th = (nx, ny, nth) if run else (x, y, th)
        s0, c0, odo = (ns, nc, nodo) if run else (s0, c0, odo)
    return x, y, th, s0, c0, odo, ok


def _lane_end(st, lane, x, y, th, s0, c0, odo, ok):
    st[_LGOOD + lane] = 1.0 if ok else 0.0
    st[_LFX + lane], st[_LFY + lane], st[_LFTH + lane], st[_LFODO + lane] = x, y, th, odo
    st[_LFS + lane], st[_LFC + lane] = s0, c0


def _lanes_split(count, st, drive):
    _runs_pass(count, st, drive)
    for lane in range(count):
        runs = ((st[_Xv0 + lane], st[_Xo0 + lane], st[_Xca + lane]),
                (st[_Xv1 + lane], st[_Xo1 + lane], st[_Xcb + lane]),
                (st[_Xvc + lane], st[_Xoc + lane], st[_Xcc + lane]))
        x, y, th, s0, c0, odo, ok = _lane_start(st, lane)
        x, y, th, s0, c0, odo, ok = _lane_arcs(x, y, th, s0, c0, odo, ok, runs, drive.h)
        _lane_end(st, lane, x, y, th, s0, c0, odo, ok & (th >= -np.pi) & (th < np.pi))


def _arc_pass(count, st, h, fv, fo, fc, src_x, src_y, src_th, src_odo, src_s, src_c):
    """One run's arc for every lane, from rows src_* into the final rows."""
    for lane in range(count):
        x, y, th = st[src_x + lane], st[src_y + lane], st[src_th + lane]
        odo, s0, c0 = st[src_odo + lane], st[src_s + lane], st[src_c + lane]
        v, om, c = st[fv + lane], st[fo + lane], st[fc + lane]
        nx, ny, nth, ns, nc, nodo = _lane_arc(x, y, th, s0, c0, odo, v, om, c * h)
        run = c > 0.0
        bad = run & (abs(nth) > trig.LIMIT)
        st[_LGOOD + lane] = 0.0 if bad else st[_LGOOD + lane]
        st[_LFX + lane], st[_LFY + lane], st[_LFTH + lane] = (nx, ny, nth) if run else (x, y, th)
        st[_LFS + lane], st[_LFC + lane] = (ns, nc) if run else (s0, c0)
        st[_LFODO + lane] = nodo if run else odo


def _lanes_arcs(count, st, drive):
    _runs_pass(count, st, drive)
    h = drive.h
    _arc_pass(count, st, h, _Xv0, _Xo0, _Xca, _LX, _LY, _LTH, _LODO, _LS0, _LC0)
    _arc_pass(count, st, h, _Xv1, _Xo1, _Xcb, _LFX, _LFY, _LFTH, _LFODO, _LFS, _LFC)
    _arc_pass(count, st, h, _Xvc, _Xoc, _Xcc, _LFX, _LFY, _LFTH, _LFODO, _LFS, _LFC)
    for lane in range(count):
        th = st[_LFTH + lane]
        inside = (th >= -np.pi) & (th < np.pi)
        st[_LGOOD + lane] = st[_LGOOD + lane] if inside else 0.0


def _lanes_two(count, st, drive):
    """Two arcs a lane in the vectorised loop (the first two runs that have sub-steps: 82 %
    of usual frames at random actions have at most two), the third, C, after it for the
    lanes that have all three."""
    _runs_pass(count, st, drive)
    h = drive.h
    for lane in range(count):
        va, oa, ca = st[_Xv0 + lane], st[_Xo0 + lane], st[_Xca + lane]
        vb, ob, cb = st[_Xv1 + lane], st[_Xo1 + lane], st[_Xcb + lane]
        vc, oc, cc = st[_Xvc + lane], st[_Xoc + lane], st[_Xcc + lane]
        has_a, has_b = ca > 0.0, cb > 0.0
        v1, o1, c1 = (va, oa, ca) if has_a else ((vb, ob, cb) if has_b else (vc, oc, cc))
        v2, o2, c2 = ((vb, ob, cb) if has_b else (vc, oc, cc)) if has_a else (
            (vc, oc, cc) if has_b else (0.0, 0.0, 0.0))
        x, y, th, s0, c0, odo, ok = _lane_start(st, lane)
        x, y, th, s0, c0, odo, ok = _lane_arcs(x, y, th, s0, c0, odo, ok,
                                               ((v1, o1, c1), (v2, o2, c2)), h)
        st[_Xca + lane] = 1.0 if has_a & has_b else 0.0   # C still to come
        _lane_end(st, lane, x, y, th, s0, c0, odo, ok)
    for lane in range(count):
        if st[_Xca + lane] != 0.0 and st[_LGOOD + lane] != 0.0:
            c = st[_Xcc + lane]
            if c > 0.0:
                nx, ny, nth, ns, nc, nodo = _lane_arc(
                    st[_LFX + lane], st[_LFY + lane], st[_LFTH + lane], st[_LFS + lane],
                    st[_LFC + lane], st[_LFODO + lane], st[_Xvc + lane], st[_Xoc + lane], c * h)
                st[_LFX + lane], st[_LFY + lane], st[_LFTH + lane] = nx, ny, nth
                st[_LFS + lane], st[_LFC + lane], st[_LFODO + lane] = ns, nc, nodo
                if abs(nth) > trig.LIMIT:
                    st[_LGOOD + lane] = 0.0
        th = st[_LFTH + lane]
        if not ((th >= -np.pi) & (th < np.pi)):
            st[_LGOOD + lane] = 0.0


def _sincos_float_quadrant(x):
    """``_kernels._sincos_reduced`` with the quadrant k mod 4 in doubles: k is a whole number
    of at most a few hundred, so k - 4 floor(k / 4) is exact, and AVX2 has no vector
    conversion of doubles to 64-bit integers (each lane went through a scalar one)."""
    k = np.floor(x * trig.TWO_OVER_PI + 0.5)
    r = (x - k * trig.PIO2_HI) - k * trig.PIO2_LO
    z = r * r
    s = r + r * z * (trig.S1 + z * (trig.S2 + z * (trig.S3 + z * (trig.S4 + z * (
        trig.S5 + z * trig.S6)))))
    c = (1.0 - 0.5 * z) + z * z * (trig.C1 + z * (trig.C2 + z * (trig.C3 + z * (trig.C4 + z * (
        trig.C5 + z * trig.C6)))))
    q = k - 4.0 * np.floor(k * 0.25)
    odd = (q == 1.0) | (q == 3.0)
    so = c if odd else s
    co = s if odd else c
    so = -so if q >= 2.0 else so
    co = -co if (q == 1.0) | (q == 2.0) else co
    return so, co


def variant(frame=None, sincos=None):
    """``_drive_range`` over 4096 robots with ``frame`` as its ``_lanes_frame`` (and
    ``sincos`` as the lanes' ``_sincos_reduced``)."""
    g = dict(vars(K))
    if sincos is not None:
        g["_sincos_reduced"] = P.jit_over(g, sincos, inline="always", **_JIT)
        g["_lane_arc"] = P.jit_over(g, K._lane_arc.py_func, inline="always", **_JIT)
    g.update({"_X" + name: globals()["_X" + name] for name in _EXTRA})
    g["_runs_pass"] = P.jit_over(g, _runs_pass, inline="always", **_JIT)
    for helper in (_arc_pass, _lane_start, _lane_arcs, _lane_end):
        g[helper.__name__] = P.jit_over(g, helper, inline="always", **_JIT)
    g["_lanes_frame"] = P.jit_over(g, frame or K._lanes_frame.py_func, error_model="numpy", **_JIT)
    drive_range = P.jit_over(g, K._drive_range.py_func, inline="always", **_JIT)

    @numba.njit(**_JIT)
    def drive_all(wheels, robots, params, lanes):
        drive_range(np.uint64(0), np.uint64(wheels.shape[0]), wheels, robots, params, lanes)
    return drive_all


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=9)
    a = ap.parse_args()
    K._jit()
    P.variants_in_situ({"default": P._drive_lanes, "copy": variant(),
                        "split": variant(_lanes_split), "arcs": variant(_lanes_arcs),
                        "quadrant": variant(sincos=_sincos_float_quadrant),
                        "two": variant(_lanes_two)}, a.rounds, N)


if __name__ == "__main__":
    main()
