"""The sine and cosine of a heading, as the simulator's step takes them (``PhysicsConfig.trig``).

Every frame takes about three: one per arc of the drivetrain and one for the camera. Two
sources give them:

* ``portable``, the default: ``sincos`` below, the same arithmetic in numpy and in the kernels,
  of IEEE additions and multiplications only, so it gives the same bits on every machine and in
  both backends; compiled into the kernels it is also faster than libm's (docs/benchmarks.md,
  "Portable sines"). Within 1 ulp of 1 of glibc's over the headings a robot has
  (``tests/test_trig.py``).
* ``libm``: numpy's ``np.sin`` and ``np.cos``, and in the compiled kernels the platform's maths
  library (glibc here); the default until 2026-12-22. Its last bit is the platform's: numpy
  computes float64 sines with its own AVX-512 code on CPUs that have AVX-512 (numpy issue
  #23523), and other systems ship other maths libraries.

``sincos``: the argument is reduced to r in [-pi/4, pi/4] by the nearest multiple k of pi/2
(Cody and Waite: pi/2 in two parts, the first with 33 bits, so that k times it is exact for
|k| < 2^20), sin r and cos r are fdlibm's minimax polynomials, and k mod 4 picks which is the
sine and their signs. Beyond ``LIMIT`` radians (and for NaN) it hands over to libm: no
simulator heading gets there (headings are wrapped onto [-pi, pi) every frame).
"""

from __future__ import annotations

import numpy as np

LIMIT = 1e5                                   # |x| [rad] up to which the reduction is exact
TWO_OVER_PI = 6.36619772367581382433e-01
PIO2_HI = 1.57079632673412561417e+00          # the first 33 bits of pi/2
PIO2_LO = 6.07710050650619224932e-11          # pi/2 - PIO2_HI
# fdlibm's __kernel_sin and __kernel_cos on [-pi/4, pi/4].
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


def sincos(x: np.ndarray, portable: bool) -> tuple[np.ndarray, np.ndarray]:
    """(sin x, cos x) of an array: libm's, or linefollow's own when ``portable``."""
    if not portable:
        return np.sin(x), np.cos(x)
    x = np.asarray(x, dtype=np.float64)
    big = ~(np.abs(x) <= LIMIT)                   # NaN too
    xr = np.where(big, 0.0, x)
    k = np.floor(xr * TWO_OVER_PI + 0.5)
    r = (xr - k * PIO2_HI) - k * PIO2_LO
    z = r * r
    s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    c = (1.0 - 0.5 * z) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    n = k.astype(np.int64) & 3
    odd = (n & 1) == 1
    so = np.where(odd, c, s)
    co = np.where(odd, s, c)
    so = np.where(n >= 2, -so, so)
    co = np.where((n == 1) | (n == 2), -co, co)
    if big.any():
        with np.errstate(invalid="ignore"):
            so = np.where(big, np.sin(x), so)
            co = np.where(big, np.cos(x), co)
    return so, co
