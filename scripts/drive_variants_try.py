"""Variants of the calibrated drivetrain against the default, alternating, in situ.

    NUMBA_NUM_THREADS=1 .venv/bin/python scripts/drive_variants_try.py [--rounds 7]

Each variant is the robot-by-robot ``_kernels._drive`` (the default before the lanes, which
hand it the frames they do not take) with one of its helpers replaced (compiled from
the same code over a globals dict that holds the replacement). The script first checks that a
variant gives the default's bytes (every robot array after each of 200 recorded frames), then
times the drivetrain of 4096 robots over those frames (``profile_step._in_situ``: CPU time of
the thread), the variants in alternating order, and prints each one's median ns per robot and
the median of its rounds' speed against the default (above 1: faster). ``copy`` is the default
compiled the same way: the tool's own null.

Variants: ``magic``, the frame's queue slot and tick phase by a multiplication with a rounded
reciprocal in place of the integer remainder (exact for step counts below 2^24); ``inline``,
the portable sine inlined into the drivetrain where the kernels call it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numba

sys.path.insert(0, str(Path(__file__).parent))
import profile_step as P  # noqa: E402

from linefollow.engines.core import _kernels as K  # noqa: E402

N = 4096
_JIT = dict(cache=False, nogil=True, _nrt=False)
# The helpers each variant compiles anew over its globals, callees first: so that they call
# the replacements.
_COPIED = ("_sincos_portable", "_arc", "_heading", "_wheel_substep", "_slots", "_drive_dynamic",
           "_drive")


def slots_magic(m, nbuf, d, k, p):
    """``_kernels._slots`` with each remainder as m - q n, q = (m ceil(2^32 / n)) >> 32."""
    mb = m - nbuf * ((m * ((1 << 32) // nbuf + 1)) >> 32) if nbuf > 1 else 0
    if nbuf == d + 1:
        ds = mb + 1 if mb + 1 < nbuf else 0
    else:
        ds = (m - d) % nbuf
    mk = m * k
    tick = p - (mk - p * ((mk * ((1 << 32) // p + 1)) >> 32))
    if tick == p:
        tick = 0
    return mb, ds, tick


def variant(inline_sines: bool = False, **helpers):
    """A loop over robots of ``_drive`` compiled with ``helpers`` in place of the module's."""
    g = dict(vars(K))
    for name in _COPIED:
        fn = helpers.get(name) or getattr(K, name).py_func
        inline = "never" if name == "_sincos_portable" and not inline_sines else "always"
        g[name] = P.jit_over(g, fn, inline=inline, **_JIT)
    g["_sincos"] = g["_sincos_portable"]
    drive = g["_drive"]

    @numba.njit(**_JIT)
    def drive_all(wheels, robots, params, lanes):
        for i in range(wheels.shape[0]):
            drive(i, wheels[i, 0], wheels[i, 1], robots, params)
    return drive_all


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    a = ap.parse_args()
    K._jit()
    K._sincos = K._sincos_portable
    P.variants_in_situ({"default": lambda w, r, d, lanes: P._drive_all(w, r, d),
                        "copy": variant(), "magic": variant(_slots=slots_magic),
                        "inline": variant(inline_sines=True)}, a.rounds, N)


if __name__ == "__main__":
    main()
