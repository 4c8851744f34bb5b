"""trig.sincos: linefollow's own sine and cosine, the same in numpy and in the kernels."""

import dataclasses
import math

import numpy as np
import pytest

from linefollow.config import ConfigError, PhysicsConfig
from linefollow.engines.core import _kernels
from linefollow.world import trig

needs_numba = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")


def _headings():
    rng = np.random.default_rng(0)
    special = [0.0, -0.0, math.pi / 4, -math.pi / 4, math.pi / 2, math.pi, -math.pi, 3.0, 1e-300,
               5e-324, 2.5, 7.0, -1234.5, trig.LIMIT, -trig.LIMIT]
    return np.concatenate([special, rng.uniform(-4.0, 4.0, 20000), rng.uniform(-1e5, 1e5, 2000)])


def test_portable_sincos_is_within_an_ulp_of_one_of_libm():
    x = _headings()
    s, c = trig.sincos(x, portable=True)
    ref_s = np.array([math.sin(v) for v in x])
    ref_c = np.array([math.cos(v) for v in x])
    assert np.abs(s - ref_s).max() <= 2.3e-16 and np.abs(c - ref_c).max() <= 2.3e-16
    assert (s * s + c * c == pytest.approx(1.0, abs=5e-16))


def test_portable_sincos_hands_big_and_odd_numbers_to_libm():
    x = np.array([2e5, -3e7, np.inf, -np.inf, np.nan])
    with np.errstate(invalid="ignore"):
        s, c = trig.sincos(x, portable=True)
        ref_s, ref_c = np.sin(x), np.cos(x)
    assert np.array_equal(s, ref_s, equal_nan=True) and np.array_equal(c, ref_c, equal_nan=True)


def test_libm_is_numpys_own():
    x = _headings()
    s, c = trig.sincos(x, portable=False)
    assert np.array_equal(s, np.sin(x)) and np.array_equal(c, np.cos(x))


@needs_numba
def test_the_kernels_sincos_is_the_numpy_one_bit_for_bit():
    import numba

    _kernels._jit()   # the helpers as numba functions (else only after some kernel was needed)

    @numba.njit
    def portable(x, out):
        for i in range(x.shape[0]):
            out[i, 0], out[i, 1] = _kernels._sincos_portable(x[i])

    @numba.njit
    def libm(x, out):
        for i in range(x.shape[0]):
            out[i, 0], out[i, 1] = _kernels._sincos_libm(x[i])

    x = np.concatenate([_headings(), [2e5, -3e7, np.inf, np.nan]])
    out = np.empty((len(x), 2))
    portable(x, out)
    with np.errstate(invalid="ignore"):
        s, c = trig.sincos(x, portable=True)
    assert np.array_equal(out[:, 0], s, equal_nan=True)
    assert np.array_equal(out[:, 1], c, equal_nan=True)
    assert (out[:, 0].view(np.uint64)[:-2] == s.view(np.uint64)[:-2]).all()   # signs of 0 too
    libm(x, out)                         # the platform's, as Python's math module
    finite = np.isfinite(x)
    assert np.array_equal(out[finite, 0], [math.sin(v) for v in x[finite]])
    assert np.array_equal(out[finite, 1], [math.cos(v) for v in x[finite]])


def test_trig_is_checked():
    with pytest.raises(ConfigError, match="trig"):
        PhysicsConfig(trig="fast")


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_portable_sines_drive_the_simulator_within_rounding_of_libm(race_city, backend):
    """The same drive with either sines: poses apart by rounding only, but apart (the choice
    reaches the step), with the kinematic and the calibrated drivetrain, the texture and the
    analytic renderer (the compiled analytic family with libm's sines is left out: its first
    compilation takes half a minute; tests/test_backends.py compares the texture's)."""
    from linefollow.config import CameraConfig, SimConfig
    from linefollow.engines.core.simulator import Simulator

    if backend == "numba" and not _kernels.AVAILABLE:
        pytest.skip("numba is not installed")
    renderers = ("texture", "analytic") if backend == "numpy" else ("texture",)
    for phys, renderer in ((p, r) for p in (PhysicsConfig(), PhysicsConfig.ideal())
                           for r in renderers):
        cam = CameraConfig(renderer=renderer)
        sims = [Simulator(race_city, 16, SimConfig(camera=cam,
                                                   physics=dataclasses.replace(phys, trig=t)),
                          backend=backend) for t in ("libm", "portable")]
        rng = np.random.default_rng(0)
        for s in sims:
            s.reset()
        for _ in range(60):
            w = rng.uniform(10.0, 20.0, size=(16, 2))
            for s in sims:
                s.step_wheels(w)
        libm, portable = sims
        assert not np.array_equal(libm.x, portable.x)
        assert np.abs(libm.x - portable.x).max() < 1e-9
        assert np.abs(libm.yaw - portable.yaw).max() < 1e-9


@pytest.mark.parametrize("renderer", ["texture", "analytic"])
def test_every_numpy_sine_of_the_step_is_the_chosen_one(monkeypatch, race_city, renderer):
    """The numpy path asks trig for every sine it takes, with the simulator's choice: the
    camera's cannot be told from the poses (its rounding seldom moves a pixel)."""
    from linefollow.config import CameraConfig, SimConfig
    from linefollow.engines.core import analytic, robot
    from linefollow.engines.core.simulator import Simulator
    from linefollow.world import camera

    asked = []

    def spy(x, portable):
        asked.append(portable)
        return trig.sincos(x, portable)

    for module in (analytic, camera, robot):
        monkeypatch.setattr(module, "sincos", spy)
    for trig_name, want in (("portable", True), ("libm", False)):
        for phys in (PhysicsConfig(trig=trig_name), PhysicsConfig.ideal()):
            phys = dataclasses.replace(phys, trig=trig_name)
            cfg = SimConfig(camera=CameraConfig(renderer=renderer), physics=phys)
            sim = Simulator(race_city, 3, cfg, backend="numpy")
            asked.clear()
            sim.reset()
            sim.step_wheels(np.full((3, 2), 15.0))
            assert len(asked) >= 3 and set(asked) == {want}
